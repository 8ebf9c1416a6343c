"""Image pyramids and the camera of each level.

A level halves the picture: blur, then average 2x2 blocks, so pixel ``i`` of a level covers
pixels ``2i, 2i+1`` of the finer one and its centre sits at ``2i + 0.5``; the level camera
(``fx / 2``, ``(X0 + 0.5) / 2 - 0.5``) renders natively on exactly that grid.
"""

from __future__ import annotations

import cv2
import numpy as np

from fapcodec.camera import Camera
from fapcodec.errors import InputError

COARSEST_WIDTH = 80  # halve while the next level stays at least this wide: CIF gives 88
MIN_WIDTH, MIN_HEIGHT = 64, 48  # smaller pictures leave the face a few pixels wide


def check_analysable(width: int, height: int, source) -> None:
    """Refuse pictures too small to analyse, naming ``source``."""
    if width < MIN_WIDTH or height < MIN_HEIGHT:
        raise InputError(
            f"{source}: {width}x{height} is too small to analyse "
            f"(at least {MIN_WIDTH}x{MIN_HEIGHT})"
        )


COARSEST_FACE_WIDTH = 32  # pixels


def auto_levels(width: int, height: int) -> int:
    levels = 1
    while width % 2 == 0 and height % 2 == 0 and width // 2 >= COARSEST_WIDTH:
        width, height, levels = width // 2, height // 2, levels + 1
    return levels


def levels_for_face(width: int, height: int, face_width: float) -> int:
    """:func:`auto_levels`, but no more than keep a face ``face_width`` pixels wide at
    least ``COARSEST_FACE_WIDTH`` wide on the coarsest level (a small face in a wide shot
    would leave too few pixels there to estimate anything)."""
    fitting = 1 + int(np.floor(np.log2(max(face_width / COARSEST_FACE_WIDTH, 1.0))))
    return max(1, min(auto_levels(width, height), fitting))


def level_camera(camera: Camera, level: int) -> Camera:
    s = 0.5**level
    return Camera(
        camera.width >> level,
        camera.height >> level,
        camera.fx * s,
        camera.fy * s,
        (camera.X0 + 0.5) * s - 0.5,
        (camera.Y0 + 0.5) * s - 0.5,
    )


def halve(image: np.ndarray) -> np.ndarray:
    blurred = cv2.GaussianBlur(image, (0, 0), 0.7)
    h, w = image.shape[:2]
    return cv2.resize(blurred, (w // 2, h // 2), interpolation=cv2.INTER_AREA)


def pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    """``[finest, ..., coarsest]`` float32 images."""
    out = [np.asarray(image, dtype=np.float32)]
    for _ in range(levels - 1):
        out.append(halve(out[-1]))
    return out
