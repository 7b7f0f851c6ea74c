"""Statistics of a study's samples: means and percentiles over the non-diverged samples, and the
Wilson interval of the failure rate.

A diverged sample's metrics are those of a run that was stopped (``metrics.Metrics``); every
statistic here is over the samples that did not diverge, ``K = {i : ¬diverged_i}``.
"""

from __future__ import annotations

import math

import numpy as np

from jaxquad.sim.metrics import Metrics

__all__ = ["STATISTICS", "Z95", "batched_metrics", "nondiverged_means", "summarize", "wilson_interval"]

STATISTICS = ("mean", "median", "p5", "p95", "p99", "max")
Z95 = 1.959963984540054  # standard normal quantile of 0.975


def batched_metrics(columns: dict) -> Metrics:
    """The batched ``Metrics`` of a study's flat columns (``metrics.named_arrays`` names); the nested
    ``estimates_final``, whose columns carry dotted names, is left empty."""
    return Metrics(*(columns.get(name, ()) for name in Metrics._fields))


def nondiverged_means(metrics: Metrics, names: tuple[str, ...]) -> dict:
    """Sample means over the non-diverged samples, and their count diverged.

    Returns ``{"diverged": N − |K|, name: (1/|K|) Σ_{i∈K} m_i for each of names}``, where a vector
    metric (last axis 3, e.g. ``torque_rms`` [N m]) counts by its norm ‖m_i‖; NaN when |K| = 0.
    ``metrics`` holds (N,) or (N, 3) arrays (a batched ``Metrics``).
    """
    ok = ~np.asarray(metrics.diverged, bool)
    out: dict[str, float] = {"diverged": int(np.sum(~ok))}
    for name in names:
        values = np.asarray(getattr(metrics, name))
        values = np.linalg.norm(values, axis=-1) if values.ndim > 1 else values
        out[name] = float(np.mean(values[ok])) if ok.any() else float("nan")
    return out


def wilson_interval(failures: int, n: int, z: float = Z95) -> tuple:
    """Wilson score interval of a binomial proportion ``k/n``:

        (p̂ + z²/2n ± z √(p̂(1 − p̂)/n + z²/4n²)) / (1 + z²/n),   p̂ = k/n

    (z = 1.96 gives 95 %). Returns ``(low, high)``; ``(0, 1)`` when n = 0.
    """
    if n == 0:
        return 0.0, 1.0
    p = failures / n
    denominator = 1.0 + z * z / n
    center = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, center - half), min(1.0, center + half)


def _statistics(values: np.ndarray) -> dict:
    """Mean, median, 5/95/99th percentiles and max over axis 0 of (M,) or (M, 3) values."""
    if len(values) == 0:
        return dict.fromkeys(STATISTICS)
    percentiles = np.percentile(values, [50, 5, 95, 99], axis=0)
    return dict(zip(STATISTICS, (np.mean(values, axis=0), *percentiles, np.max(values, axis=0))))


def summarize(columns: dict, rank_by: str = "pos_rms_window", worst: int = 5) -> dict:
    """Statistics of a study's columns (``{name: (N, ...) array}`` with ``index`` and every field
    of ``metrics.Metrics``).

    Every metric except ``diverged`` and ``diverge_time`` gets ``STATISTICS`` over the non-diverged
    samples (per component for vector metrics); ``diverged`` gives the count, the rate with its
    Wilson 95 % interval, the indices (sorted) and the times [s]; ``worst`` the ``worst``
    non-diverged samples with the largest ``rank_by`` (a vector metric by its norm).
    """
    diverged = np.asarray(columns["diverged"], bool)
    index = np.asarray(columns["index"])
    n, failures = len(diverged), int(np.sum(diverged))
    ok = ~diverged
    metrics = {  # a nested metric's columns are named by dotted paths (metrics.named_arrays)
        name: _statistics(np.asarray(values)[ok])
        for name, values in columns.items()
        if name.split(".")[0] in Metrics._fields and name not in ("diverged", "diverge_time")
    }
    rank = np.asarray(columns[rank_by])
    rank = (np.linalg.norm(rank, axis=-1) if rank.ndim > 1 else rank)[ok]
    ranked = np.argsort(-rank, kind="stable")[:worst]
    return {
        "samples": n,
        "diverged": {
            "count": failures,
            "rate": failures / n if n else None,
            "wilson95": list(wilson_interval(failures, n)),
            "indices": index[diverged],
            "times_s": np.asarray(columns["diverge_time"])[diverged],
        },
        "metrics": metrics,
        "worst": {"by": rank_by, "indices": index[ok][ranked], "values": rank[ranked]},
    }
