"""Robust, damped least squares for the parameter update of one analysis step.

The update is the maximum a-posteriori solution of eq. (9) under a zero-mean Gaussian
prior on each parameter's change since the previous frame, ``d = a - a_previous``:
``(A^T W A + L) x = A^T W b - L d`` with ``L = diag((noise / prior)^2)``. The prior is on
the whole change, not on one iteration's step, so weakly observed combinations (inner
against outer lip) cannot random-walk over the iterations. A FAP that the picture cannot show (its region hidden or
out of view) has an almost empty column in ``A``, so the prior dominates and it stays put
instead of exploding; well-observed parameters have diagonals many orders larger, so the
prior does not bias them, and at convergence (``b`` explained) the update is zero anyway.
"""

from __future__ import annotations

import numpy as np

from fapcodec.analysis.system import LinearSystem

HUBER_K = 2.0  # residuals beyond 2 robust sigmas get weight k sigma / |r|
LUMA_NOISE = 2.0  # expected rms of eq. (9)'s right side not explained by motion (levels)
PRIOR_TRANSLATION = 10.0  # mm: a plausible change between two frames
PRIOR_FAP = 0.2  # of the FAP's range
MARQUARDT = 1e-3  # extra damping relative to each diagonal entry


def prior_weights(n_translations: int, n_parameters: int) -> np.ndarray:
    prior = np.full(n_parameters, PRIOR_FAP)
    prior[:n_translations] = PRIOR_TRANSLATION
    return (LUMA_NOISE / prior) ** 2


def damped_solve(system: LinearSystem, w, active, prior, change):
    """argmin ||sqrt(w) (A x - b)||^2 + sum(prior (change + x)^2), over ``active``."""
    Aa = system.A[:, active]
    Aw = Aa * w[:, None]
    H = Aw.T @ Aa
    g = Aw.T @ system.b - prior[active] * change[active]
    H[np.diag_indices_from(H)] += MARQUARDT * np.diag(H) + prior[active]
    x = np.zeros(system.A.shape[1])
    x[active] = np.linalg.solve(H, g)
    return x


def robust_update(system: LinearSystem, active, prior, change, reweight=1):
    """Solve, re-weight outlier pixels (Huber), solve again. Returns (update, residual rms).

    ``change`` is the estimate's change since the previous frame, before this update."""
    w = np.ones(len(system.b))
    x = damped_solve(system, w, active, prior, change)
    for _ in range(reweight):
        r = system.A @ x - system.b
        sigma = 1.4826 * np.median(np.abs(r)) + 1e-6
        huber = np.minimum(1.0, HUBER_K * sigma / np.maximum(np.abs(r), 1e-12))
        x = damped_solve(system, w * huber, active, prior, change)
    r = system.A @ x - system.b
    return x, float(np.sqrt(np.mean(r * r))) if len(r) else 0.0
