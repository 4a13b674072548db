"""Exhaustive search for Saaty-scale 4x4 pairwise matrices that reproduce the paper's Table I.

Every reciprocal 4x4 matrix is fixed by its upper triangle (a12, a13, a14, a23, a24, a34);
with each entry on Saaty's scale {1/9, ..., 1/2, 1, 2, ..., 9} there are 17^6 (about 24
million) of them. For all of them this script computes the principal-eigenvector weights
and Saaty's consistency ratio (CR), vectorised with numpy in chunks, and reports for each
category of Table I:

* ``closest``: the matrix nearest to Table I by the largest per-weight difference
  (L-infinity), ties broken by the Euclidean distance, then by CR;
* ``consistent``: the same, among matrices with CR < ``--cr-limit`` only
  (``consistent_euclidean``: the same with the Euclidean distance as the first key);
* ``least_inconsistent_within_tol``: among matrices whose every weight is within ``--tol``
  of Table I, the one with the lowest CR;
* how many matrices are within the tolerance, and how many of those are consistent.

Run ``python tools/ahp_search.py`` (under a minute on one core); it prints JSON.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from fractions import Fraction

import numpy as np

from sar_common.cli_help import HelpFormatter

CRITERIA = ("time_efficiency", "energy_efficiency", "obstacle_avoidance", "human_preference")

TABLE1 = {
    "l1": (0.417, 0.417, 0.083, 0.083),
    "l2": (0.083, 0.083, 0.417, 0.417),
    "l3": (0.136, 0.191, 0.042, 0.631),
    "l4": (0.103, 0.137, 0.724, 0.035),
}

RANDOM_INDEX_4 = 0.90
UPPER = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
SCALE = tuple(Fraction(1, k) for k in range(9, 1, -1)) + tuple(Fraction(k) for k in range(1, 10))
SQUARINGS = 10
RESIDUAL_TOL = 1e-10
RANKINGS = {
    "closest": ("all", ("linf", "l2", "cr")),
    "consistent": ("cr", ("linf", "l2", "cr")),
    "consistent_euclidean": ("cr", ("l2", "linf", "cr")),
    "least_inconsistent_within_tol": ("tol", ("cr", "linf", "l2")),
}


def scale_text(value: Fraction) -> str:
    """Saaty value as it is written in the TOML file: ``"1/3"`` or ``"5"``."""
    return str(value.numerator) if value.denominator == 1 else f"1/{value.denominator}"


def perron(matrices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal eigenvectors (summing to 1) and eigenvalues of a stack of positive matrices.

    Repeated squaring, renormalised each time, converges to the rank-one Perron projector
    whose row sums are the Perron vector; any matrix whose residual |Aw - lambda w| stays
    above ``RESIDUAL_TOL`` is recomputed with ``numpy.linalg.eig``.
    """
    power = matrices.copy()
    for _ in range(SQUARINGS):
        power = power @ power
        power /= power.sum(axis=(1, 2), keepdims=True)
    weights = power.sum(axis=2)
    weights /= weights.sum(axis=1, keepdims=True)
    product = np.einsum("nij,nj->ni", matrices, weights)
    lam = product.sum(axis=1)
    residual = np.abs(product - lam[:, None] * weights).max(axis=1)
    slow = np.flatnonzero(residual > RESIDUAL_TOL)
    for index in slow:
        values, vectors = np.linalg.eig(matrices[index])
        k = int(np.argmax(values.real))
        vector = np.abs(vectors[:, k].real)
        weights[index] = vector / vector.sum()
        lam[index] = values[k].real
    return weights, lam


def _top(keys: tuple[np.ndarray, ...], mask: np.ndarray, top: int) -> np.ndarray:
    """Indices of the ``top`` rows selected by ``mask``, ordered by ``keys`` (first key first)."""
    rows = np.flatnonzero(mask)
    if len(rows) > top:
        first = keys[0][rows]
        cut = np.partition(first, top - 1)[top - 1]
        rows = rows[first <= cut]
    order = np.lexsort(tuple(k[rows] for k in reversed(keys)))
    return rows[order[:top]]


def search(tol: float, cr_limit: float, top: int) -> dict:
    """Scan all 17^6 upper triangles and collect, per Table I category, the best matrices."""
    values = np.array([float(v) for v in SCALE])
    n_values = len(values)
    tail = np.array(list(itertools.product(range(n_values), repeat=4)), dtype=np.int64)
    targets = {name: np.array(w) for name, w in TABLE1.items()}
    lists: dict[str, dict[str, list]] = {name: {kind: [] for kind in RANKINGS} for name in TABLE1}
    counts = {name: {"within_tol": 0, "within_tol_consistent": 0} for name in TABLE1}
    n_consistent = 0
    for i, j in itertools.product(range(n_values), repeat=2):
        idx = np.column_stack([np.full(len(tail), i), np.full(len(tail), j), tail])
        upper = values[idx]
        matrices = np.ones((len(idx), 4, 4))
        for column, (r, c) in enumerate(UPPER):
            matrices[:, r, c] = upper[:, column]
            matrices[:, c, r] = 1.0 / upper[:, column]
        weights, lam = perron(matrices)
        cr = (lam - 4.0) / 3.0 / RANDOM_INDEX_4
        consistent = cr < cr_limit
        n_consistent += int(consistent.sum())
        for name, target in targets.items():
            diff = np.abs(weights - target)
            metric = {"linf": diff.max(axis=1), "l2": np.sqrt((diff**2).sum(axis=1)), "cr": cr}
            within = metric["linf"] <= tol
            masks = {"all": np.ones(len(idx), dtype=bool), "cr": consistent, "tol": within}
            counts[name]["within_tol"] += int(within.sum())
            counts[name]["within_tol_consistent"] += int((within & consistent).sum())
            for kind, (mask_name, key_names) in RANKINGS.items():
                keys = tuple(metric[k] for k in key_names)
                for k in _top(keys, masks[mask_name], top):
                    sort_key = tuple(float(key[k]) for key in keys)
                    entry = (sort_key, tuple(int(x) for x in idx[k]), weights[k], cr[k])
                    lists[name][kind].append(entry)
                lists[name][kind] = sorted(lists[name][kind], key=lambda e: e[0])[:top]

    def describe(entry: tuple, target: np.ndarray) -> dict:
        _, indices, w, cr_value = entry
        diff = np.abs(w - target)
        return {
            "upper": [scale_text(SCALE[k]) for k in indices],
            "weights": [round(float(x), 5) for x in w],
            "cr": round(float(cr_value), 5) + 0.0,
            "max_abs_diff": round(float(diff.max()), 5),
            "euclidean_diff": round(float(np.sqrt((diff**2).sum())), 5),
        }

    report = {}
    for name, target in targets.items():
        described = {
            kind: [describe(e, target) for e in entries] for kind, entries in lists[name].items()
        }
        report[name] = {
            "table1": list(TABLE1[name]),
            **counts[name],
            **{kind: (rows[0] if rows else None) for kind, rows in described.items()},
            **{f"{kind}_top": rows for kind, rows in described.items()},
        }
    return {
        "criteria": list(CRITERIA),
        "upper_order": ["a12", "a13", "a14", "a23", "a24", "a34"],
        "tol": tol,
        "cr_limit": cr_limit,
        "matrices_searched": n_values**6,
        "matrices_consistent": n_consistent,
        "categories": report,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the search and print the best matrices per Table I category as JSON."""
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=HelpFormatter
    )
    parser.add_argument("--tol", type=float, default=0.005, help="per-weight tolerance")
    parser.add_argument("--cr-limit", type=float, default=0.1, help="consistency limit")
    parser.add_argument("--top", type=int, default=5, help="matrices listed per category")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    result = search(args.tol, args.cr_limit, args.top)
    result["seconds"] = round(time.perf_counter() - start, 1)
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
