"""BT.601 limited-range ("studio swing") colour conversion.

The codec measures its error on luma the way the video-coding literature does, so every
file format goes through this one matrix: Y spans 16..235 and Cb/Cr span 16..240.
"""

from __future__ import annotations

import numpy as np

from fapcodec.errors import InputError

# Rows give Y, Cb, Cr from R, G, B on the 0..255 scale (ITU-R BT.601, section 2.5.3).
_RGB_TO_YCC = (
    np.array(
        [
            [65.481, 128.553, 24.966],
            [-37.797, -74.203, 112.0],
            [112.0, -93.786, -18.214],
        ]
    )
    / 255.0
)
_OFFSET = np.array([16.0, 128.0, 128.0])
_YCC_TO_RGB = np.linalg.inv(_RGB_TO_YCC)


def _check_rgb(rgb: np.ndarray) -> None:
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an HxWx3 RGB image, got shape {rgb.shape}")


def rgb_to_luma(rgb: np.ndarray) -> np.ndarray:
    """Y of an RGB image on the 0..255 scale, unrounded so float renders keep sub-steps."""
    _check_rgb(rgb)
    # float64 keeps white and black exactly at 235 and 16 after the cast.
    luma = rgb.astype(np.float64, copy=False) @ _RGB_TO_YCC[0] + _OFFSET[0]
    return luma.astype(np.float32)


def lit(rgb: np.ndarray, gain: float, offset: float) -> np.ndarray:
    """``rgb`` (uint8) under another light: its luma becomes ``gain * Y + offset`` (the
    analysis' illumination model, fapcodec.analysis.estimator), R, G and B changing alike,
    so that colours keep their hue; uint8, rounded and clipped."""
    if gain == 1.0 and offset == 0.0:
        return rgb
    # Y = 16 + (Y weights) . RGB with weights summing to 219/255
    shift = ((gain - 1.0) * _OFFSET[0] + offset) * 255.0 / 219.0
    return _to_uint8(rgb.astype(np.float32) * np.float32(gain) + np.float32(shift))


def rgb_to_yuv420(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Y, U (Cb), V (Cr) uint8 planes; chroma is the mean of each 2x2 block (JPEG siting)."""
    _check_rgb(rgb)
    height, width = rgb.shape[:2]
    if height % 2 or width % 2:
        raise InputError(f"frame size {width}x{height} is odd; 4:2:0 needs even sizes")
    rgb = rgb.astype(np.float64, copy=False)
    luma = rgb @ _RGB_TO_YCC[0] + _OFFSET[0]
    # The matrix is linear, so averaging RGB first equals averaging Cb/Cr, at a quarter cost.
    # four strided slices: the same sums of integers as a reshaped mean, without its copy
    block_mean = (rgb[0::2, 0::2] + rgb[1::2, 0::2] + rgb[0::2, 1::2] + rgb[1::2, 1::2]) * 0.25
    chroma = block_mean @ _RGB_TO_YCC[1:].T + _OFFSET[1:]
    return _to_uint8(luma), _to_uint8(chroma[..., 0]), _to_uint8(chroma[..., 1])


def yuv420_to_rgb(Y: np.ndarray, U: np.ndarray, V: np.ndarray) -> np.ndarray:
    """HxWx3 uint8 RGB; chroma is repeated over its 2x2 block, the inverse of the averaging."""
    height, width = Y.shape
    if U.shape != (height // 2, width // 2) or V.shape != U.shape or height % 2 or width % 2:
        raise ValueError(f"planes {Y.shape}, {U.shape}, {V.shape} are not 4:2:0")
    ycc = np.empty((height, width, 3))
    ycc[..., 0] = Y
    ycc[..., 1] = U.repeat(2, axis=0).repeat(2, axis=1)
    ycc[..., 2] = V.repeat(2, axis=0).repeat(2, axis=1)
    return _to_uint8((ycc - _OFFSET) @ _YCC_TO_RGB.T)


def _to_uint8(values: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(values), 0, 255).astype(np.uint8)
