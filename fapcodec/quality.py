"""Picture quality as the video-coding literature measures it: luma PSNR, peak 255.

Used by ``report``/``info --reference`` and by ``make bench``, for fapcodec and for the
classic codecs alike, so every figure in a table is computed the same way.
"""

from __future__ import annotations

import numpy as np

PEAK = 255.0
MAX_PSNR_DB = 99.0  # identical pictures: a finite figure that tables and JSON can carry


def psnr(reference: np.ndarray, test: np.ndarray, mask: np.ndarray | None = None) -> float:
    """PSNR in dB of ``test`` against ``reference`` (same shape), over ``mask`` if given
    (a boolean picture; an empty mask gives NaN), capped at :data:`MAX_PSNR_DB`."""
    reference = np.asarray(reference, dtype=np.float64)
    test = np.asarray(test, dtype=np.float64)
    if reference.shape != test.shape:
        raise ValueError(f"pictures differ in shape: {reference.shape} and {test.shape}")
    error = (reference - test) ** 2
    if mask is not None:
        if not np.any(mask):
            return float("nan")
        error = error[np.asarray(mask, bool)]
    mse = float(np.mean(error))
    if mse <= PEAK**2 / 10 ** (MAX_PSNR_DB / 10):
        return MAX_PSNR_DB
    return float(10.0 * np.log10(PEAK**2 / mse))


def differing(values) -> np.ndarray:
    """The per-frame PSNRs of the frames that differ from their reference. An identical
    frame's capped figure stands for an infinite one, which a mean would count as
    MAX_PSNR_DB. NaN (an empty mask) is left out too."""
    values = np.asarray(values, dtype=np.float64)
    return values[np.isfinite(values) & (values < MAX_PSNR_DB)]


def identical_count(values) -> int:
    """How many of the per-frame PSNRs are of frames identical to their reference."""
    return int(np.sum(np.asarray(values, dtype=np.float64) >= MAX_PSNR_DB))


def mean_psnr(values) -> float:
    """The mean PSNR of the frames that differ (:func:`differing`); MAX_PSNR_DB when every
    frame is identical, NaN when there is no frame."""
    shown = differing(values)
    if len(shown):
        return float(np.mean(shown))
    return MAX_PSNR_DB if identical_count(values) else float("nan")
