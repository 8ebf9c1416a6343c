"""The bound of new pictures of the person (``benchmarks.retexture``): a re-take shows the
picture it was taken from, and the frames between move it with the model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmarks.retexture import retaken_lumas
from fapcodec.model import load_model
from fapcodec.pipeline.decoder import decoded_pictures, open_stream
from fapcodec.video import rgb_to_yuv420

PERSON = Path(__file__).resolve().parents[2] / "bitstreams" / "person.fapc"


@pytest.mark.slow
def test_a_retaken_frame_shows_its_picture_and_the_next_moves_it(gl):
    model = load_model()
    stream = open_stream(PERSON, model)
    decoded = [p.rgb for p in decoded_pictures(stream, model)]
    # a reference the stream's pictures are not: theirs 30 levels brighter
    reference = [np.clip(f.astype(np.int16) + 30, 0, 255).astype(np.uint8) for f in decoded]
    plain = list(retaken_lumas(stream, model, reference, 0))
    retaken = list(retaken_lumas(stream, model, reference, 2))
    lumas = [rgb_to_yuv420(f)[0].astype(float) for f in reference]
    shown = [rgb_to_yuv420(f)[0].astype(float) for f in decoded]
    # never re-taken: the decoder's own pictures
    assert all(np.abs(p - s).max() <= 1 for p, s in zip(plain, shown, strict=True))
    # re-taken at frames 2 and 4: those frames show the reference's own picture
    for t in (2, 4):
        assert np.mean(np.abs(retaken[t] - lumas[t]) <= 1) > 0.99
    # frame 3 moves frame 2's picture with the model: close to the reference, far from
    # the stream's own picture (30 levels darker)
    assert np.mean(np.abs(retaken[3] - lumas[3])) < 3.0
    assert np.mean(np.abs(retaken[3] - shown[3])) > 20.0
    assert np.array_equal(retaken[1], plain[1])  # before the first re-take: as decoded
