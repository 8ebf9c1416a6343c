"""MediaPipe's short-range face detector (BlazeFace, 128x128 input): every face in a frame
with its box and six keypoints."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import cv2
import numpy as np

from fapcodec.landmarks.crop import Crop, to_pixels
from fapcodec.landmarks.models import DETECTOR, load_net

INPUT_SIZE = 128
MIN_SCORE = 0.5
NMS_OVERLAP = 0.3
SCORE_CLIP = 100.0  # logits beyond it saturate the sigmoid anyway
# keypoint rows of Face.keypoints; "right" is the person's (the image's left)
RIGHT_EYE, LEFT_EYE, NOSE_TIP, MOUTH, RIGHT_EAR, LEFT_EAR = range(6)


@dataclass(frozen=True)
class Face:
    """A detected face in frame pixels (pixel centres at integers)."""

    box: np.ndarray  # (x0, y0, x1, y1)
    keypoints: np.ndarray  # (6, 2), rows RIGHT_EYE .. LEFT_EAR
    score: float

    @property
    def area(self) -> float:
        return float(np.prod(np.maximum(self.box[2:] - self.box[:2], 0.0)))


def check_rgb(rgb: np.ndarray) -> None:
    """The networks take 8-bit RGB pictures."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB picture, got {rgb.shape} {rgb.dtype}")


@cache
def anchors() -> np.ndarray:
    """The 896 anchor centres (x, y) in [0, 1]: a 16x16 grid with 2 anchors a cell (stride
    8), then 8x8 with 6 (the three stride-16 layers merged); every anchor is 1x1."""
    rows = []
    for stride, per_cell in ((8, 2), (16, 6)):
        cells = INPUT_SIZE // stride
        centres = (np.arange(cells) + 0.5) / cells
        x, y = np.meshgrid(centres, centres)
        grid = np.stack([x.ravel(), y.ravel()], axis=1)
        rows.append(np.repeat(grid, per_cell, axis=0))
    return np.concatenate(rows)


def letterbox(shape: tuple[int, ...]) -> Crop:
    """The square window of the whole frame, padded on its shorter side."""
    height, width = shape[:2]
    return Crop((width / 2, height / 2), float(max(width, height)))


def input_blob(rgb: np.ndarray, window: Crop) -> np.ndarray:
    """The letterboxed frame as a (1, 3, 128, 128) blob in [-1, 1], black padding."""
    crop = window.warp(rgb, INPUT_SIZE, border=cv2.BORDER_CONSTANT)
    return (crop.astype(np.float32) / 127.5 - 1.0).transpose(2, 0, 1)[None]


def decode(regressors: np.ndarray, logits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boxes (n, 4: x0 y0 x1 y1) with keypoints (n, 6, 2), in [0, 1] of the input, and
    scores (n,), of the anchors scoring at least MIN_SCORE."""
    clipped = np.clip(logits.reshape(-1).astype(np.float64), -SCORE_CLIP, SCORE_CLIP)
    scores = 1.0 / (1.0 + np.exp(-clipped))
    keep = scores >= MIN_SCORE
    raw = regressors.reshape(-1, 16)[keep].astype(np.float64) / INPUT_SIZE
    centres = anchors()[keep]
    middle = raw[:, 0:2] + centres
    half = raw[:, 2:4] / 2
    boxes = np.concatenate([middle - half, middle + half], axis=1)
    keypoints = raw[:, 4:16].reshape(-1, 6, 2) + centres[:, None, :]
    return np.concatenate([boxes, keypoints.reshape(-1, 12)], axis=1), scores[keep]


def overlap(box: np.ndarray, others: np.ndarray) -> np.ndarray:
    """Intersection over union of ``box`` with each row of ``others`` (x0 y0 x1 y1)."""
    low = np.maximum(box[:2], others[:, :2])
    high = np.minimum(box[2:4], others[:, 2:4])
    inter = np.prod(np.clip(high - low, 0.0, None), axis=1)
    area = np.prod(box[2:4] - box[:2])
    areas = np.prod(others[:, 2:4] - others[:, :2], axis=1)
    return inter / np.maximum(area + areas - inter, 1e-12)


def weighted_nms(rows: np.ndarray, scores: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """MediaPipe's weighted non-maximum suppression: each best remaining detection takes
    the score-weighted mean of every detection overlapping it by more than NMS_OVERLAP."""
    order = np.argsort(-scores, kind="stable")
    rows, scores = rows[order], scores[order]
    merged = []
    while len(rows):
        cluster = overlap(rows[0], rows) > NMS_OVERLAP
        cluster[0] = True
        weights = scores[cluster]
        mean = (rows[cluster] * weights[:, None]).sum(axis=0) / weights.sum()
        merged.append((mean, float(scores[0])))
        rows, scores = rows[~cluster], scores[~cluster]
    return merged


class FaceDetector:
    """The detector network, loaded once."""

    def __init__(self, directory: Path | None = None):
        self.net = load_net(DETECTOR, directory)
        self.outputs = self.net.getUnconnectedOutLayersNames()

    def __call__(self, rgb: np.ndarray) -> list[Face]:
        """Every face in ``rgb`` (H, W, 3 uint8), the largest first."""
        check_rgb(rgb)
        window = letterbox(rgb.shape)
        self.net.setInput(input_blob(rgb, window))
        results = dict(zip(self.outputs, self.net.forward(self.outputs), strict=True))
        rows, scores = decode(results["regressors"], results["classificators"])
        faces = [_to_frame(row, score, window) for row, score in weighted_nms(rows, scores)]
        return sorted(faces, key=lambda face: -face.area)


def _to_frame(row: np.ndarray, score: float, window: Crop) -> Face:
    points = to_pixels(window.to_frame(row.reshape(-1, 2) * INPUT_SIZE, INPUT_SIZE))
    return Face(box=points[:2].reshape(4), keypoints=points[2:], score=score)


def detect_faces(rgb: np.ndarray, directory: Path | None = None) -> list[Face]:
    """Every face in an RGB frame, the largest first (a detector loaded for the call)."""
    return FaceDetector(directory)(rgb)
