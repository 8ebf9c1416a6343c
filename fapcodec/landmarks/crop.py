"""Square, rotated windows of a frame, warped to a network's input and back.

Coordinates here are continuous: (0, 0) is the top-left corner of the top-left pixel, so
a pixel's centre is at +0.5, as the networks were trained. :func:`to_pixels` moves them
to fapcodec's convention (pixel centres at integers).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Crop:
    """A window of side ``side`` frame pixels centred at ``centre``, its x axis turned by
    ``angle`` (radians, image coordinates: positive turns x towards +y, i.e. down)."""

    centre: tuple[float, float]
    side: float
    angle: float = 0.0

    def to_crop(self, size: int) -> np.ndarray:
        """The 2x3 affine from continuous frame to continuous crop coordinates (``size``
        pixels across)."""
        c, s = np.cos(self.angle), np.sin(self.angle)
        scale = size / self.side
        rotation = scale * np.array([[c, s], [-s, c]])
        offset = size / 2 - rotation @ np.asarray(self.centre, np.float64)
        return np.hstack([rotation, offset[:, None]])

    def warp(self, image: np.ndarray, size: int, border: int = cv2.BORDER_REPLICATE):
        """The window resampled (bilinear) to ``size`` x ``size``."""
        affine = self.to_crop(size)
        # warpAffine maps pixel centres to pixel centres: shift by half a pixel both sides
        affine[:, 2] += affine[:, :2].sum(axis=1) * 0.5 - 0.5
        return cv2.warpAffine(
            image, affine, (size, size), flags=cv2.INTER_LINEAR, borderMode=border, borderValue=0
        )

    def to_frame(self, points: np.ndarray, size: int) -> np.ndarray:
        """Crop points (n, 2) or (n, 3), continuous coordinates of a ``size`` crop, in the
        frame; a third coordinate (depth) is scaled like x."""
        points = np.asarray(points, np.float64)
        affine = self.to_crop(size)
        inverse = np.linalg.inv(affine[:, :2])
        xy = (points[:, :2] - affine[:, 2]) @ inverse.T
        if points.shape[1] == 2:
            return xy
        return np.column_stack([xy, points[:, 2] * self.side / size])


def crop_around(points: np.ndarray, scale: float, angle: float) -> Crop:
    """The square window ``scale`` times the longer side of the points' axis-aligned
    bounding box, centred on it (MediaPipe's rect from landmarks, square_long)."""
    low, high = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
    centre = (low + high) / 2
    return Crop((float(centre[0]), float(centre[1])), float(scale * (high - low).max()), angle)


def level_angle(start: np.ndarray, end: np.ndarray) -> float:
    """The angle of the line from ``start`` to ``end`` (image coordinates): the crop turned
    by it shows that line level."""
    dx, dy = np.asarray(end[:2], np.float64) - np.asarray(start[:2], np.float64)
    return float(np.arctan2(dy, dx))


def to_pixels(points: np.ndarray) -> np.ndarray:
    """Continuous coordinates to pixel-centre ones (x and y only; depth is unchanged)."""
    out = np.array(points, np.float64)
    out[..., :2] -= 0.5
    return out


def from_pixels(points: np.ndarray) -> np.ndarray:
    """Pixel-centre coordinates to continuous ones (x and y only)."""
    out = np.array(points, np.float64)
    out[..., :2] += 0.5
    return out
