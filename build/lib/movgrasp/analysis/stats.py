"""Confidence intervals for success rates.

The paper reports success rates over 10 trials per cell (section V-A, Table I) without
an interval. We add the Wilson score interval (Wilson 1927; recommended for small n by
Brown, Cai & DasGupta 2001, *Statist. Sci.* 16:101), which stays inside [0, 1] and is
not degenerate at 0/n or n/n, the cells that matter most here.
"""

from __future__ import annotations

import math
from statistics import NormalDist

from movgrasp.errors import ConfigError


def z_value(confidence: float) -> float:
    """Two-sided standard-normal quantile for ``confidence`` (0.95 -> 1.959964)."""
    if not 0.0 < confidence < 1.0:
        raise ConfigError(f"report.tables.confidence must lie strictly between 0 and 1, got {confidence}")
    return NormalDist().inv_cdf(0.5 + confidence / 2.0)


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for ``successes`` out of ``trials`` (no continuity correction).

    Returns ``(nan, nan)`` for zero trials (no information). The bounds are clipped to
    [0, 1] only against rounding error.
    """
    if trials < 0 or successes < 0 or successes > trials:
        raise ValueError(f"need 0 <= successes <= trials, got {successes}/{trials}")
    if trials == 0:
        return (math.nan, math.nan)
    z = z_value(confidence)
    p = successes / trials
    z2n = z * z / trials
    centre = (p + z2n / 2.0) / (1.0 + z2n)
    half = z * math.sqrt(p * (1.0 - p) / trials + z2n / (4.0 * trials)) / (1.0 + z2n)
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return (low, high)
