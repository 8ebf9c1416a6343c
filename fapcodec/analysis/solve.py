"""Robust least squares for the parameter update of one analysis step.

Some combinations of parameters barely change the picture: a FAP whose region is hidden,
MPEG-4's inner against outer lip FAPs, lips pushed along the line of sight. Solving for
them amplifies noise; shrinking every parameter towards its previous value (ridge) biases
the well observed ones. The update is solved instead in the eigenbasis of the normal
equations, whitened by a prior on each parameter's per-frame change: a direction whose
information from the picture exceeds the prior's is solved for exactly (no bias), and the
others are held (no drift). ``mu`` is the Levenberg-Marquardt damping the frame estimator
(fapcodec.analysis.estimator) raises when a step made the fit worse.
"""

from __future__ import annotations

import functools

import numpy as np

from fapcodec.analysis.system import LinearSystem

HUBER_K = 2.0  # residuals beyond 2 robust sigmas get weight k sigma / |r|
HUBER_FLOOR = 1.0  # grey levels: the smallest sigma the robust weights assume
LUMA_NOISE = 2.0  # rms of eq. (9)'s right side that motion does not explain (grey levels)
PRIOR_TRANSLATION = 10.0  # mm: a plausible change between two frames
PRIOR_FAP = 0.05  # of the FAP range: below this precision a direction is not observed


def prior_weights(n_translations: int, n_parameters: int, noise: float = LUMA_NOISE):
    """Information weights of the per-step prior, relative to pixels of rms ``noise``."""
    prior = np.full(n_parameters, PRIOR_FAP)
    prior[:n_translations] = PRIOR_TRANSLATION
    return (noise / prior) ** 2


def huber_weights(system: LinearSystem) -> np.ndarray:
    """Down-weight pixels whose temporal difference is an outlier (occlusions, specular
    or model errors): weight 1 within ``HUBER_K`` robust sigmas, ``k sigma / |r|`` beyond."""
    r = np.abs(system.b)
    # a floor: where the images agree almost everywhere the median is 0, not the noise
    sigma = max(1.4826 * float(np.median(r)), HUBER_FLOOR)
    return np.minimum(1.0, HUBER_K * sigma / np.maximum(r, 1e-12))


class ObservableSolver:
    """The normal equations of one system, whitened by the prior and diagonalised once, so
    that retrying a step with more damping costs nothing.

    ``anchor`` (information weights, like ``prior``) optionally pulls the parameters'
    absolute values, ``state``, towards 0: on real video, where the model never matches
    the picture exactly, an expression the picture does not clearly show relaxes to
    neutral instead of wandering.

    ``shown`` tells, per parameter, whether it moves any pixel of the system at all,
    whatever that pixel's weight: a FAP whose region is hidden (an eyeball under a closed
    lid) does not."""

    def __init__(
        self,
        A: np.ndarray,
        b: np.ndarray,
        weights: np.ndarray,
        prior: np.ndarray,
        anchor: np.ndarray | None = None,
        state: np.ndarray | None = None,
        priors: int = 0,
    ):
        # for ``shown``, asked when a stage ends, not every step; the first ``priors``
        # rows are pulls of a prior (LinearSystem.priors), which show nothing
        self._A = A[priors:]
        Aw = A * weights[:, None]
        normal, right = Aw.T @ A, Aw.T @ b
        if anchor is not None:
            normal = normal + np.diag(anchor)
            right = right - anchor * state
        self.scale = 1.0 / np.sqrt(prior)  # whitening by the prior's standard deviations
        H = normal * np.outer(self.scale, self.scale)
        g = right * self.scale
        information, directions = np.linalg.eigh(H)
        observable = information >= 1.0  # the picture says more than the prior
        self.information = information[observable]
        self.directions = directions[:, observable]
        self.projected = self.directions.T @ g

    @functools.cached_property
    def shown(self) -> np.ndarray:
        """(parameters,) bool: the column moves some pixel (see the class docstring)."""
        return (self._A != 0.0).any(axis=0)

    def step(self, mu: float) -> np.ndarray:
        """The update of the system's parameters under damping ``mu``."""
        weights = self.projected / (self.information * (1.0 + mu))
        return self.scale * (self.directions @ weights)


def damped_solve(system: LinearSystem, weights, active, prior, mu: float) -> np.ndarray:
    """The update over the ``active`` columns of ``system`` (zero elsewhere)."""
    x = np.zeros(system.A.shape[1])
    x[active] = ObservableSolver(system.A[:, active], system.b, weights, prior[active]).step(mu)
    return x
