"""The paper's experiments in this simulator: Table III, Fig. 7, Fig. 8, drone profiles.

``stats`` (intervals, moving means), ``store`` (files, provenance, where results may be
written), ``tables`` (aggregation and the Markdown tables), ``speed`` (learning speed
from training logs), ``figures`` (Fig. 7 and Fig. 8), ``runner`` (the ``run``,
``report`` and ``profiles`` commands) and ``cli`` (their command line, behind
``tools/reproduce.py``).
"""
