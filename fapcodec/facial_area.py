"""The facial area of a reference video, found in the picture itself (not from a head model).

Comparisons with other codecs need one facial area for every codec, so it must not come
from fapcodec's own model fit: it is OpenCV's bundled Haar frontal-face box (the detector
of ``fapcodec.analysis.first_frame``) on the first reference frame, enlarged about its
centre and held for the whole clip. A box fixed for the clip is what the classic
comparisons use (the held-back reference figures in ../shared/clips/README); a per-frame
detection would jitter, miss frames and make the measured area depend on the content."""

from __future__ import annotations

import numpy as np

from fapcodec.analysis.first_frame import detect_face_box
from fapcodec.errors import InputError

# The Haar box spans about brows to mouth and cheek to cheek; 20 % more in each dimension
# takes in the chin, the forehead and the face's outline, where a talking head moves.
ENLARGE = 0.20


def face_box(luma: np.ndarray, enlarge: float = ENLARGE) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)``, half-open pixel bounds of the largest Haar face in ``luma``
    (an HxW picture on the 0..255 scale; the detector of the first-frame fit), grown by
    ``enlarge`` of its width and height about its centre and clipped to the picture;
    InputError if no face is found."""
    gray = np.clip(np.rint(luma), 0, 255).astype(np.uint8)
    height, width = gray.shape
    found = detect_face_box(gray)
    if found is None:
        raise InputError("no face found in the first reference frame (OpenCV Haar cascade)")
    x, y, w, h = found
    cx, cy = x + w / 2, y + h / 2
    half_w, half_h = w * (1 + enlarge) / 2, h * (1 + enlarge) / 2
    return (
        max(round(cx - half_w), 0),
        max(round(cy - half_h), 0),
        min(round(cx + half_w), width),
        min(round(cy + half_h), height),
    )


def facial_area_mask(luma: np.ndarray, enlarge: float = ENLARGE) -> np.ndarray:
    """HxW boolean mask of :func:`face_box` on ``luma`` (the first reference frame), for
    ``fapcodec.quality.psnr(reference, test, mask)`` on every frame of the clip."""
    x0, y0, x1, y1 = face_box(luma, enlarge)
    mask = np.zeros(np.shape(luma), dtype=bool)
    mask[y0:y1, x0:x1] = True
    return mask
