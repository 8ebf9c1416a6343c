"""Robust, damped least squares for the parameter update of one analysis step.

The update is the maximum a-posteriori solution of eq. (9) under a zero-mean Gaussian
prior on each parameter's change since the previous frame, ``d = a - a_previous``:
``(A^T W A + L + mu diag(A^T W A)) x = A^T W b - L d`` with ``L = diag((noise/prior)^2)``.
The prior is on the whole change, not on one step, so weakly observed combinations (inner
against outer lip) cannot random-walk over the iterations; a FAP that the picture cannot
show (its region hidden) has an almost empty column in ``A`` and stays put. ``mu`` is the
Levenberg-Marquardt damping the tracker raises when a step made the fit worse.
"""

from __future__ import annotations

import numpy as np

from fapcodec.analysis.system import LinearSystem

HUBER_K = 2.0  # residuals beyond 2 robust sigmas get weight k sigma / |r|
HUBER_FLOOR = 1.0  # luma levels: the smallest sigma the robust weights assume
LUMA_NOISE = 2.0  # rms of eq. (9)'s right side that motion does not explain (levels)
PRIOR_TRANSLATION = 10.0  # mm: a plausible change between two frames
PRIOR_FAP = 0.05  # of the FAP range: per-frame changes at 12.5 Hz are mostly smaller


def prior_weights(n_translations: int, n_parameters: int) -> np.ndarray:
    prior = np.full(n_parameters, PRIOR_FAP)
    prior[:n_translations] = PRIOR_TRANSLATION
    return (LUMA_NOISE / prior) ** 2


def huber_weights(system: LinearSystem) -> np.ndarray:
    """Down-weight pixels whose temporal difference is an outlier (occlusions, specular
    or model errors): weight 1 within ``HUBER_K`` robust sigmas, ``k sigma / |r|`` beyond."""
    r = np.abs(system.b)
    # a floor: where the images agree almost everywhere the median is 0, not the noise
    sigma = max(1.4826 * float(np.median(r)), HUBER_FLOOR)
    return np.minimum(1.0, HUBER_K * sigma / np.maximum(r, 1e-12))


def damped_solve(system: LinearSystem, weights, active, prior, change, mu: float):
    """The damped MAP update over the ``active`` parameters (zero elsewhere)."""
    Aa = system.A[:, active]
    Aw = Aa * weights[:, None]
    H = Aw.T @ Aa
    g = Aw.T @ system.b - prior[active] * change[active]
    H[np.diag_indices_from(H)] *= 1.0 + mu
    H[np.diag_indices_from(H)] += prior[active]
    x = np.zeros(system.A.shape[1])
    x[active] = np.linalg.solve(H, g)
    return x
