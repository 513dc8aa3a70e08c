"""Confidence intervals of success rates, shared by the command line's summaries and the
benchmark's tables."""

from __future__ import annotations

import math

Z95 = 1.959963984540054  #: two-sided 95 % normal quantile


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion ``successes / n`` (both in [0, 1]).
    ``n = 0`` gives the uninformative (0, 1)."""
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, n], got {successes} of {n}")
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


__all__ = ["Z95", "wilson_interval"]
