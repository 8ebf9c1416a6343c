"""Over how many pixels the decoded face's error is correlated: the area of its
autocorrelation inside the head's silhouette (what ``fapcodec.analysis.landmark_rows``
weighs a landmark row against, ERROR_CORRELATION_PIXELS).

The error of every ``EVERY``-th frame, inside the silhouette shrunk by ``EDGE`` pixels
(the seam's blend is not the model's error) and less its mean there, is correlated with
itself at every shift within ``RADIUS`` pixels, normalised by the pixels both copies
cover; the area is the sum of the normalised correlation over those shifts (1 for an
error independent from pixel to pixel)."""

from __future__ import annotations

import cv2
import numpy as np

EVERY = 4
EDGE = 2
RADIUS = 10


class ErrorCorrelation:
    """Accumulates frames' errors; :attr:`pixels` is the area over those given so far."""

    def __init__(self) -> None:
        size = 2 * RADIUS + 1
        self._products = np.zeros((size, size))
        self._overlaps = np.zeros((size, size))
        self._frames = 0

    def add(self, frame: int, reference: np.ndarray, decoded: np.ndarray, face: np.ndarray):
        """Frame ``frame``'s luma ``reference`` and ``decoded`` and the silhouette ``face``."""
        if frame % EVERY:
            return
        kernel = np.ones((2 * EDGE + 1, 2 * EDGE + 1), np.uint8)
        inside = cv2.erode(face.astype(np.uint8), kernel).astype(np.float64)
        if inside.sum() < 2:
            return
        error = (reference.astype(np.float64) - decoded) * inside
        error[inside > 0] -= error[inside > 0].mean()
        shape = (2 * error.shape[0], 2 * error.shape[1])  # zero-padded: no wrap-around
        lags = np.r_[0 : RADIUS + 1, -RADIUS:0]
        for accumulated, picture in ((self._products, error), (self._overlaps, inside)):
            spectrum = np.fft.rfft2(picture, shape)
            correlation = np.fft.irfft2(spectrum * np.conj(spectrum), shape)
            accumulated += correlation[np.ix_(lags, lags)]
        self._frames += 1

    @property
    def pixels(self) -> float | None:
        """The correlation's area in pixels (None before any frame)."""
        if not self._frames or self._products[0, 0] <= 0:
            return None
        covariance = self._products / np.maximum(self._overlaps, 1.0)
        correlation = covariance / covariance[0, 0]
        rows, columns = np.meshgrid(*(np.r_[0 : RADIUS + 1, -RADIUS:0],) * 2, indexing="ij")
        return float(correlation[np.hypot(rows, columns) <= RADIUS].sum())
