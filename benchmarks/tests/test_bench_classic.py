"""The bench's helpers: classic-codec sweeps, the rate interpolation, the facial area, the
conforming of a clip to CIF 12.5 Hz."""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest

from benchmarks.classic import CODECS, code_clip, rate_for_psnr, sweep
from benchmarks.clip import CIF, conform
from fapcodec.errors import InputError
from fapcodec.facial_area import ENLARGE, face_box, facial_area_mask
from fapcodec.video import Y4MWriter

FPS = Fraction(25, 2)
WIDTH, HEIGHT, FRAMES = 128, 96, 6


@pytest.fixture(scope="module")
def tiny_clip():
    """A textured pattern drifting across the picture, with chroma, seeded."""
    rng = np.random.default_rng(7)
    texture = rng.integers(40, 215, size=(HEIGHT + FRAMES, WIDTH + 2 * FRAMES)).astype(float)
    texture = (texture + np.roll(texture, 1, 0) + np.roll(texture, 1, 1)) / 3  # less noise-like
    frames = []
    for k in range(FRAMES):
        Y = texture[k : k + HEIGHT, 2 * k : 2 * k + WIDTH].astype(np.uint8)
        U = np.full((HEIGHT // 2, WIDTH // 2), 110 + 3 * k, np.uint8)
        V = np.full((HEIGHT // 2, WIDTH // 2), 140, np.uint8)
        frames.append((Y, U, V))
    return frames


@pytest.fixture(scope="module")
def centre_mask():
    mask = np.zeros((HEIGHT, WIDTH), bool)
    mask[HEIGHT // 4 : 3 * HEIGHT // 4, WIDTH // 4 : 3 * WIDTH // 4] = True
    return mask


@pytest.mark.parametrize("codec", CODECS, ids=[c.encoder for c in CODECS])
def test_sweep_rates_fall_and_quality_follows(codec, tiny_clip, centre_mask):
    # three points of the codec's own sweep: its best, a middle one and its lowest rate
    short = dataclasses.replace(codec, sweep=(codec.sweep[0], codec.sweep[-3], codec.sweep[-1]))
    points = sweep(short, tiny_clip, FPS, centre_mask)
    totals = [p["total_kbit_per_s"] for p in points]
    assert totals == sorted(totals, reverse=True) and len(set(totals)) == 3
    for kind in ("psnr_db", "facial_psnr_db"):
        quality = [p[kind] for p in points]
        assert all(math.isfinite(q) and 10 < q < 99 for q in quality)
        assert quality == sorted(quality, reverse=True)  # less rate, less PSNR
    for point in points:
        # total = intra picture + inter frames, each rate over its own frames
        total_bits = point["total_kbit_per_s"] * 1000 * FRAMES / float(FPS)
        inter_bits = point["inter_kbit_per_s"] * 1000 * (FRAMES - 1) / float(FPS)
        assert total_bits == pytest.approx(8 * point["intra_bytes"] + inter_bits)
        assert 0 < inter_bits < total_bits


@pytest.mark.parametrize("codec", CODECS, ids=[c.encoder for c in CODECS])
def test_coding_is_repeatable(codec, tiny_clip):
    first = code_clip(codec, tiny_clip, FPS, codec.sweep[2])
    second = code_clip(codec, tiny_clip, FPS, codec.sweep[2])
    assert first.packet_bytes == second.packet_bytes
    assert len(first.decoded_luma) == FRAMES
    for a, b in zip(first.decoded_luma, second.decoded_luma, strict=True):
        np.testing.assert_array_equal(a, b)


def test_x264_packets_carry_no_version_sei(tiny_clip):
    x264 = next(c for c in CODECS if c.encoder == "libx264")
    kept = code_clip(dataclasses.replace(x264, packet_filter=None), tiny_clip, FPS, 30)
    stripped = code_clip(x264, tiny_clip, FPS, 30)
    # only the first packet holds the SEI; the pictures decode the same without it
    assert stripped.packet_bytes[1:] == kept.packet_bytes[1:]
    assert stripped.packet_bytes[0] < kept.packet_bytes[0] - 200
    for a, b in zip(stripped.decoded_luma, kept.decoded_luma, strict=True):
        np.testing.assert_array_equal(a, b)


RATES, PSNRS = [1.0, 2.0, 4.0, 8.0], [30.0, 32.0, 34.0, 36.0]


def test_rate_interpolation_is_linear_in_log_rate():
    assert rate_for_psnr(RATES, PSNRS, 33.0).kbit_per_s == pytest.approx(math.sqrt(8))
    assert rate_for_psnr(RATES, PSNRS, 34.0).kbit_per_s == pytest.approx(4.0)
    assert rate_for_psnr(RATES, PSNRS, 35.5).kbit_per_s == pytest.approx(8 * 2**-0.25)
    # the order of the points does not matter
    shuffled = rate_for_psnr(RATES[::-1], PSNRS[::-1], 33.0)
    assert shuffled.kbit_per_s == pytest.approx(math.sqrt(8)) and not shuffled.upper_bound


def test_rate_interpolation_beyond_the_curve():
    above = rate_for_psnr(RATES, PSNRS, 36.5)
    assert above.kbit_per_s is None and above.text() == "not reached"
    below = rate_for_psnr(RATES, PSNRS, 25.0)  # the lowest rate already does better
    assert below.upper_bound and below.kbit_per_s == 1.0 and below.text() == "<= 1.00"


def test_rate_interpolation_takes_the_lowest_crossing():
    # a curve that dips (as a codec's sweep can): the first crossing from low rates counts
    needed = rate_for_psnr([1.0, 2.0, 4.0, 8.0], [30.0, 33.0, 32.0, 35.0], 31.5)
    assert needed.kbit_per_s == pytest.approx(2**0.5)


def test_facial_area_of_the_rendered_head(gl, renderer, scene):
    from fapcodec.video import rgb_to_luma

    luma = rgb_to_luma(renderer.render_colour(scene.vertices(scene.layout.zeros())))
    x0, _, x1, _ = face_box(luma, enlarge=0.0)
    gx0, gy0, gx1, gy1 = face_box(luma)
    # grown by ENLARGE about the same centre
    assert gx1 - gx0 == pytest.approx((x1 - x0) * (1 + ENLARGE), abs=1)
    assert (gx0 + gx1) / 2 == pytest.approx((x0 + x1) / 2, abs=1)
    mask = facial_area_mask(luma)
    assert mask.dtype == bool and mask.sum() == (gx1 - gx0) * (gy1 - gy0)
    nose = scene.vertices(scene.layout.zeros())[scene.model.feature_points["9.3"]]
    X, Y = scene.camera.project(nose)
    assert mask[round(Y), round(X)]


def test_no_face_is_a_clear_error():
    with pytest.raises(InputError, match="no face found"):
        facial_area_mask(np.full((288, 352), 128.0))


def test_conform_crops_to_11_9_scales_and_resamples(tmp_path):
    # 30 Hz, 330x262: 11:9 keeps 320 columns, 4 cut on the left (even, for the chroma)
    # and 6 on the right; each frame's luma is 20 + 2 * its index
    path = tmp_path / "clip.y4m"
    chroma = np.full((131, 165), 128, np.uint8)
    with Y4MWriter(path, 330, 262, Fraction(30)) as writer:
        for index in range(30):
            Y = np.full((262, 330), 20 + 2 * index, np.uint8)
            Y[:, :4] = Y[:, -6:] = 0  # what the centre crop removes
            writer.write_yuv(Y, chroma, chroma)
    frames = conform(path, max_frames=100)
    assert len(frames) == 12 + 1  # instants 0, 0.08, ..., 0.96 s within the 1 s clip
    for k, (Y, U, V) in enumerate(frames):
        assert Y.shape == (CIF[1], CIF[0]) and U.shape == V.shape == (CIF[1] // 2, CIF[0] // 2)
        shown = math.floor(k * 30 / 12.5)  # the latest source frame at k / 12.5 s
        assert np.all(20 + 2 * shown == Y)
    assert len(conform(path, max_frames=5)) == 5
