"""Reproduce the paper's Table III, Fig. 7 and Fig. 8 and the drone-design study in this simulator.

    python tools/reproduce.py run [--algos ddpg,td3,...] [--seeds 0,1,2] [--steps 300000]
    python tools/reproduce.py run --only ahp_td3:1 --only td3:2
    python tools/reproduce.py collect --runs RUNS --records OUT/cells --write-results
    python tools/reproduce.py report [--cells results/reproduce/cells]
    python tools/reproduce.py profiles [--policy runs/reproduce/ahp_td3_s0/policy.pt]

``run`` trains every (algorithm, seed) cell on the training world into
``<runs>/ALGO_sSEED`` (resuming from its checkpoint) and evaluates its ``policy.pt`` on
E1, E2, E3 with fixed world seeds from 1,000,000, writing ``<out>/cells/ALGO_sSEED.json``;
a cell whose JSON already holds the same steps and episodes is skipped. Cells run in
parallel, one per ``--threads`` CPUs: as Ray tasks when ray is installed (a local
instance, or a cluster with ``--address``), else in local worker processes; a worker
that dies is started again and resumes (docs/CLUSTER.md). ``collect`` copies the
finished cells (record, logs, policy, failure-mode traces) into ``results/reproduce/cells``
and the logs of those still training into ``in_training/``. ``report``
aggregates the cells in ``--cells`` into ``table3.md`` / ``table3.json`` (mean and 95 %
Student-t confidence half-width over seeds), ``fig7_curves.png`` (training curves) and
``fig8_paths_e2.png`` (the seed-0 policies flown on one E2 world). ``profiles`` evaluates
one policy under each survivor drone-design profile into ``drone_profiles.md`` / ``.json``.
Every command writes to ``--out`` (default ``out/reproduce``); into ``results/`` only with
``--write-results``, and never dropping what is there without ``--force``. The code is
the package ``tools/reproduction/``.
"""

from reproduction.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
