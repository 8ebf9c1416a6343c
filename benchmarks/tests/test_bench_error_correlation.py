"""The error's correlation area (benchmarks.error_correlation) on errors of known area."""

from __future__ import annotations

import cv2
import numpy as np

from benchmarks.error_correlation import ErrorCorrelation


def area_of(errors: list[np.ndarray]) -> float:
    face = np.zeros((144, 176), bool)
    face[20:124, 30:146] = True
    measure = ErrorCorrelation()
    reference = np.full(face.shape, 128.0)
    for frame, error in enumerate(errors):
        measure.add(frame, reference, reference - error, face)
    return measure.pixels


def test_an_error_independent_from_pixel_to_pixel_spans_one_pixel():
    rng = np.random.default_rng(1)
    assert abs(area_of([rng.normal(0, 5, (144, 176)) for _ in range(8)]) - 1.0) < 0.2


def test_a_blurred_error_spans_the_blur_area():
    """White noise blurred by a Gaussian of sigma s is correlated as a Gaussian of sigma
    s * sqrt(2): an area of 4 pi s^2."""
    rng = np.random.default_rng(2)
    sigma = 1.5
    errors = [cv2.GaussianBlur(rng.normal(0, 20, (144, 176)), (0, 0), sigma) for _ in range(16)]
    assert abs(area_of(errors) - 4 * np.pi * sigma**2) < 0.15 * 4 * np.pi * sigma**2


def test_only_every_fourth_frame_counts():
    measure = ErrorCorrelation()
    assert measure.pixels is None
    face = np.ones((72, 88), bool)
    noise = np.random.default_rng(3).normal(0, 5, face.shape)
    for frame in (1, 2, 3):
        measure.add(frame, noise, np.zeros_like(noise), face)
    assert measure.pixels is None
    measure.add(4, noise, np.zeros_like(noise), face)
    assert measure.pixels is not None


def test_the_landmark_rows_weigh_no_more_pixels_than_any_clip_measures():
    """ERROR_CORRELATION_PIXELS comes from ``make bench-real``: at most the smallest area
    the committed results hold, for every clip they hold."""
    import json
    from pathlib import Path

    from fapcodec.analysis.landmark_rows import ERROR_CORRELATION_PIXELS

    results = Path(__file__).parents[1] / "results" / "real_video.json"
    clips = json.loads(results.read_text())
    areas = [
        r["fapcodec"]["error_correlation_pixels"] for r in clips.values() if "failure" not in r
    ]
    assert len(areas) == len(clips)
    assert min(areas) >= ERROR_CORRELATION_PIXELS
