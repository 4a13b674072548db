"""The paper's experiments in this simulator: Table III, Fig. 7, Fig. 8, drone profiles.

``stats`` (intervals: Student t, the two-stage bootstrap; moving means), ``paired``
(Table III's intervals over seeds and episodes, the tests paired by episode seed, the
ablation), ``store`` (files, provenance, where results may be
written), ``tables`` (aggregation and the Markdown tables), ``speed`` (learning speed
from training logs), ``figures`` (Fig. 7 and Fig. 8), ``plotting`` (writes a figure, for
them and the other tools' plots), ``runner`` (the ``run``, ``report`` and ``profiles``
commands) and ``cli`` (their command line, behind ``tools/reproduce.py``). ``run``'s
grid: ``cell`` (one cell, train and evaluate, as a unit of work), ``scheduler`` (hands
the cells to a backend, writes their records), ``ray_backend`` and ``local_backend``
(Ray tasks, or local worker processes) and ``progress`` (the live lines, read from the
run folders).
"""
