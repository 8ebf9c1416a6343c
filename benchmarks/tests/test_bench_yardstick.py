"""The yardstick of ``make bench-real``: changed-pixel PSNR, the floor, expression
fidelity, the contact sheet."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.expression import expression_fidelity, expression_figures
from benchmarks.sheet import GAP, TITLE, contact_sheet, sheet_size, write_contact_sheet
from benchmarks.yardstick import (
    CHANGE_THRESHOLD,
    FLOOR,
    changed_pixels,
    measure_videos,
    pooled_psnr,
    sheet_frames,
)
from fapcodec.quality import MAX_PSNR_DB

H, W = 8, 10


def frames_with_a_moving_square():
    """Frame 0 flat at 100; frame 1 has a 2x2 square at 160 (60 levels: changed) and a
    pixel at 110 (10 levels: below the threshold); frame 2 the square 2 columns on."""
    first = np.full((H, W), 100, np.uint8)
    one = first.copy()
    one[2:4, 2:4] = 160
    one[6, 6] = 100 + CHANGE_THRESHOLD - 6
    two = first.copy()
    two[2:4, 4:6] = 160
    return [first, one, two]


def test_changed_pixels_are_those_beyond_the_threshold():
    first, one, _ = frames_with_a_moving_square()
    mask = changed_pixels(one, first)
    assert mask.sum() == 4 and mask[2:4, 2:4].all()
    edge = first.copy()
    edge[0, 0] = 100 + CHANGE_THRESHOLD  # exactly the threshold: not changed
    edge[0, 1] = 100 - CHANGE_THRESHOLD - 1  # darker by more: changed (no uint8 wrap)
    assert changed_pixels(edge, first).tolist()[0][:2] == [False, True]


def test_pooled_psnr():
    assert pooled_psnr(4 * 100.0, 4) == pytest.approx(10 * math.log10(255**2 / 100))
    assert math.isnan(pooled_psnr(0.0, 0))
    assert pooled_psnr(0.0, 5) == MAX_PSNR_DB


def test_changed_pixel_psnr_pools_the_squared_errors_over_the_clip():
    reference = frames_with_a_moving_square()
    # a codec 10 levels off at the square in frame 1 and 30 levels off in frame 2, exact
    # everywhere else (the sub-threshold pixel, too)
    decoded = [f.astype(float) for f in reference]
    decoded[1][2:4, 2:4] -= 10
    decoded[2][2:4, 4:6] += 30
    figures = measure_videos(reference, ({"codec": d} for d in decoded), box=None)
    # 8 changed pixels: 4 * 10^2 + 4 * 30^2 = 4000, MSE 500 (a per-frame mean would differ)
    codec = figures["videos"]["codec"]
    assert codec["changed_psnr_db"] == pytest.approx(10 * math.log10(255**2 / 500))
    assert figures["changed_pixel_share"] == pytest.approx(8 / (2 * H * W))
    # the floor shows frame 0: 60 levels off at all 8 changed pixels
    floor = figures["videos"][FLOOR]
    assert floor["changed_psnr_db"] == pytest.approx(10 * math.log10(255**2 / 3600))
    assert codec["changed_gain_over_floor_db"] == pytest.approx(10 * math.log10(3600 / 500))
    assert floor["changed_gain_over_floor_db"] == 0.0
    assert codec["facial_psnr_db"] is None and floor["facial_psnr_db"] is None


def test_the_floor_is_frame_0_shown_throughout():
    reference = frames_with_a_moving_square()
    box = np.zeros((H, W), bool)
    box[1:5, 1:7] = True  # the square's frames 1 and 2 places
    figures = measure_videos(reference, ({} for _ in reference), box)
    floor = figures["videos"][FLOOR]
    # frame 0 is identical and left out of the means, as fapcodec.quality.mean_psnr does
    assert floor["identical_frames"] == 1
    full_1 = 10 * math.log10(255**2 / ((4 * 60**2 + 10**2) / (H * W)))
    full_2 = 10 * math.log10(255**2 / (4 * 60**2 / (H * W)))
    assert floor["psnr_db"] == pytest.approx((full_1 + full_2) / 2)
    in_box = 10 * math.log10(255**2 / (4 * 60**2 / 24))  # 24 pixels in the box
    assert floor["facial_psnr_db"] == pytest.approx(in_box)


def test_a_static_clip_has_no_changed_pixels():
    still = [np.full((H, W), 50, np.uint8)] * 3
    figures = measure_videos(still, ({"codec": f} for f in still), box=None)
    assert figures["changed_pixel_share"] == 0.0
    assert figures["videos"]["codec"]["changed_psnr_db"] is None
    assert figures["videos"]["codec"]["changed_gain_over_floor_db"] is None
    assert figures["videos"]["codec"]["psnr_db"] == MAX_PSNR_DB  # every frame identical


def test_sheet_frames_spread_to_the_last():
    assert sheet_frames(150) == [0, 37, 74, 112, 149]
    assert sheet_frames(3) == [0, 1, 2]
    assert sheet_frames(1) == [0]


def test_expression_fidelity_of_synthetic_tracks():
    t = np.linspace(0, 4 * np.pi, 50)
    mouth = 0.5 + 0.4 * np.sin(t)
    same = expression_fidelity(mouth, mouth)
    assert same["correlation"] == pytest.approx(1.0) and same["mean_abs_difference"] == 0.0
    # half the amplitude, shifted: still perfectly correlated, 0.1 + 0.2 |sin| apart
    damped = expression_fidelity(mouth, 0.6 + 0.2 * np.sin(t))
    assert damped["correlation"] == pytest.approx(1.0)
    assert damped["mean_abs_difference"] == pytest.approx(np.mean(np.abs(0.1 - 0.2 * np.sin(t))))
    opposite = expression_fidelity(mouth, 1.0 - mouth)
    assert opposite["correlation"] == pytest.approx(-1.0)
    assert opposite["frames"] == 50


def test_expression_fidelity_leaves_out_missing_landmarks_and_constant_tracks():
    reference = np.array([0.1, 0.5, np.nan, 0.3, 0.9])
    decoded = np.array([0.2, 0.4, 0.7, np.nan, 0.8])
    figures = expression_fidelity(reference, decoded)
    assert figures["frames"] == 3
    assert figures["mean_abs_difference"] == pytest.approx(0.1)
    assert figures["correlation"] == pytest.approx(
        np.corrcoef([0.1, 0.5, 0.9], [0.2, 0.4, 0.8])[0, 1]
    )
    frozen = expression_fidelity(reference, np.full(5, 0.3))  # a face that never moves
    assert frozen["correlation"] is None and frozen["mean_abs_difference"] is not None
    with pytest.raises(ValueError, match="one length"):
        expression_fidelity([1.0, 2.0], [1.0, 2.0, 3.0])
    figures = expression_figures(
        {"mouth_opening": [0.1, 0.2, 0.4], "eye_opening": [1.0, 1.0, 0.0]},
        {"mouth_opening": [0.1, 0.3, 0.5]},
    )
    assert list(figures) == ["mouth_opening"]


def test_contact_sheet_size_and_content(tmp_path):
    import cv2

    frames = [0, 3, 6, 9, 12]
    light = [np.full((48, 64), 200, np.uint8)] * 5
    dark = [np.full((48, 64), 20, np.uint8)] * 5
    path = tmp_path / "sheet.png"
    write_contact_sheet(path, [("reference", light), ("decoded", dark)], frames, (8, 8, 40, 40))
    sheet = cv2.imread(str(path))
    width, height = sheet_size(2, 5, 64, 48)
    assert (width, height) == (5 * 64 + 4 * GAP, 2 * (TITLE + 48))
    assert sheet.shape == (height, width, 3)
    # below the labels and inside the box: each row's own picture
    assert (sheet[TITLE + 30, 20] == 200).all()
    assert (sheet[2 * TITLE + 48 + 30, 20] == 20).all()
    assert (sheet[TITLE + 8, 20] != 200).any()  # the box outline at y0
    with pytest.raises(ValueError, match="has 4 pictures"):
        contact_sheet([("short", light[:4])], frames)
