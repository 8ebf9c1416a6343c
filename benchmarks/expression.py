"""Expression fidelity: how closely a decoded face opens its mouth and eyes as the real one.

The inputs are per-frame opening tracks, one value per frame, measured the same way on the
reference and on the decoded video (from facial landmarks, e.g. the lip gap and the lid
gap over the face's size). This module only compares tracks; it measures no picture, so
the figures exist only where a landmark detector has supplied both tracks.

- correlation: Pearson's, over the frames where both tracks have a value; whether the
  decoded face opens and closes when the real one does, whatever the scale;
- mean absolute difference: in the tracks' own unit; how far the openings are apart.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from fapcodec.landmarks import opening_tracks

OPENINGS = ("mouth_opening", "eye_opening")


def expression_fidelity(reference, decoded) -> dict:
    """Correlation and mean absolute difference of two opening tracks of one clip.

    Frames where either track is NaN (no landmarks found) are left out of both figures.
    The correlation is None when fewer than two frames remain or either track is constant
    there (it is undefined); the difference is None when no frame remains."""
    reference = np.asarray(reference, dtype=np.float64)
    decoded = np.asarray(decoded, dtype=np.float64)
    if reference.ndim != 1 or reference.shape != decoded.shape:
        raise ValueError(
            f"tracks must be one value per frame, of one length: {reference.shape}, {decoded.shape}"
        )
    both = np.isfinite(reference) & np.isfinite(decoded)
    a, b = reference[both], decoded[both]
    correlation = None
    if len(a) >= 2 and np.ptp(a) > 0 and np.ptp(b) > 0:
        correlation = float(np.corrcoef(a, b)[0, 1])
    return {
        "frames": int(both.sum()),
        "correlation": correlation,
        "mean_abs_difference": float(np.mean(np.abs(a - b))) if len(a) else None,
    }


def opening_tracks_of_luma(lumas: Iterable[np.ndarray]) -> dict[str, np.ndarray]:
    """The mouth and eye (both eyes' mean) opening tracks of a video given as 8-bit luma
    pictures, from facial landmarks (NaN where no face is found)."""
    tracks = opening_tracks(np.repeat(np.asarray(y)[..., None], 3, axis=2) for y in lumas)
    return {"mouth_opening": tracks[:, 0], "eye_opening": tracks[:, 1:].mean(axis=1)}


def expression_figures(
    reference: Mapping[str, object], decoded: Mapping[str, object]
) -> dict[str, dict]:
    """:func:`expression_fidelity` of each track of :data:`OPENINGS` that both have."""
    return {
        name: expression_fidelity(reference[name], decoded[name])
        for name in OPENINGS
        if name in reference and name in decoded
    }
