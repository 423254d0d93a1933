"""Long-run covariance of correlated scores: the Newey-West estimate and its bandwidth.

The intervals of :mod:`~wmr_mujoco.analysis.identify` come from the sandwich
``(X^T X)^-1 S (X^T X)^-1`` whose middle ``S`` is the long-run covariance of the scores
``x_k e_k``: with residuals correlated from period to period, ``S`` is not ``sum x_k e_k^2
x_k^T`` and ordinary least-squares intervals come out too narrow. References: Newey and West
(1987), the Bartlett kernel; Andrews (1991), the AR(1) plug-in bandwidth.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["andrews_bandwidth", "newey_west"]

Array = NDArray[np.float64]


def andrews_bandwidth(scores: Array) -> int:
    """Andrews (1991) AR(1) plug-in lag of the Bartlett kernel for the ``(n, p)`` scores:
    ``1.1447 (alpha n)^(1/3)`` with ``alpha`` from an AR(1) fit of each score (its
    coefficient clipped to +-0.97), at least 1 and at most ``n / 4``."""
    n = len(scores)
    num = den = 0.0
    for a in scores.T:
        x, y = a[:-1], a[1:]
        xx = float(x @ x)
        if xx <= 0.0:
            continue
        rho = min(max(float(x @ y) / xx, -0.97), 0.97)
        s2 = float(np.mean((y - rho * x) ** 2))
        num += 4.0 * rho**2 * s2**2 / ((1.0 - rho) ** 6 * (1.0 + rho) ** 2)
        den += s2**2 / (1.0 - rho) ** 4
    alpha = num / den if den > 0 else 0.0
    return int(min(max(1, math.ceil(1.1447 * (alpha * n) ** (1.0 / 3.0))), max(1, n // 4)))


def newey_west(scores: Array, lag: int) -> Array:
    """Newey-West ``S = sum_|l|<=L (1 - |l|/(L+1)) Gamma_l`` of the ``(n, p)`` scores.

    Computed exactly as ``sum_k W_k W_k^T / (L+1)`` over the window sums ``W_k`` of
    ``L + 1`` consecutive scores of the zero-padded series: ``O(n p^2)``, whatever ``L``.
    """
    p = scores.shape[1]
    padded = np.vstack([np.zeros((lag, p)), scores, np.zeros((lag, p))])
    cum = np.vstack([np.zeros((1, p)), np.cumsum(padded, axis=0)])
    sums = cum[lag + 1 :] - cum[: -(lag + 1)]
    return (sums.T @ sums) / (lag + 1)
