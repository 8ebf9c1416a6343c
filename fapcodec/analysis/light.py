"""The light of a real video's frame from its luma's distribution.

The light is one gain and offset of the whole decoded picture (docs/FORMAT.md, version
1.2): ``I_real = (1 + g) I_synth + o``. Estimated as two more unknowns of eq. (9), as for
video of the model, its least-squares gain is the regression slope of the real face on
the synthetic one, and on a real face the model never sits exactly: where the two
disagree by a pixel or two the slope falls towards 0 and the offset rises towards the
mean. The decoder then shows the whole picture greyed (a salesman's frames faded to half
their contrast), the cost a misfit pays in squared error shown as a light the camera
never had.

A change of exposure maps every grey level to another, wherever the pixel is; a motion
only moves pixels about. So the light is the line through the quantile-quantile plot of
the real frame against the decoder's unlit picture at the frame's estimate, over the
whole picture: the head moving across the picture, a hand waved in front of it, leave
the distribution of grey levels nearly as it was, where they move a least-squares fit.
"""

from __future__ import annotations

import numpy as np

# The quantiles the line is fitted through: all but the extremes, where clipping at black
# and white and a few bright or dark pixels that come and go (a window, a shadow) decide
QUANTILES = np.linspace(0.05, 0.95, 19)
# a synthetic picture whose quantiles span less than this (grey levels) shows no contrast
# to scale: only the offset is seen
FLAT_LEVELS = 1.0


def matched_light(real: np.ndarray, synthetic: np.ndarray) -> tuple[float, float]:
    """The gain and offset (gain - 1, offset in grey levels) that map the grey levels of
    ``synthetic`` onto those of ``real``: the least-squares line through their quantiles."""
    shown = quantiles(synthetic, QUANTILES)
    seen = quantiles(real, QUANTILES)
    spread = shown - shown.mean()
    if shown[-1] - shown[0] < FLAT_LEVELS:
        return 0.0, float(seen.mean() - shown.mean())
    gain = float(spread @ (seen - seen.mean()) / (spread @ spread))
    return gain - 1.0, float(seen.mean() - gain * shown.mean())


def quantiles(values: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``np.quantile(values, q)`` (its linear method), from a histogram where ``values``
    are 8-bit grey levels (a frame's luma, the decoder's rounded picture): order
    statistics are counted, not partitioned, and interpolated as numpy does."""
    flat = np.ravel(values)
    grey = flat.dtype == np.uint8 or (
        flat.size > 0 and np.min(flat) >= 0 and np.max(flat) <= 255
    )  # false for NaN too, whose comparisons fail
    levels = flat.astype(np.uint8) if grey else None
    if not grey or not np.array_equal(levels, flat):
        return np.quantile(np.asarray(flat, np.float64), q)
    counted = np.cumsum(np.bincount(levels, minlength=256))
    position = (flat.size - 1) * np.asarray(q, np.float64)
    below = np.floor(position)
    gamma = position - below
    # the value of sorted rank r is the first level whose cumulative count exceeds r
    a = np.searchsorted(counted, below, side="right").astype(np.float64)
    b = np.searchsorted(counted, np.minimum(below + 1, flat.size - 1), side="right")
    difference = b - a
    return np.where(gamma >= 0.5, b - difference * (1 - gamma), a + difference * gamma)
