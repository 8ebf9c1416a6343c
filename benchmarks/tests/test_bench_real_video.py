"""``make bench-real``: a clip through encode and report --reference, and its table."""

from __future__ import annotations

import subprocess

import pytest

from benchmarks.clip import FAPCODEC
from benchmarks.real_video import clip_results, print_table


@pytest.mark.slow
def test_a_clip_goes_through_encode_and_report(gl, tmp_path, capsys):
    clip = tmp_path / "head.y4m"
    synth = ["synth", "--script", "talking", "--frames", "4", "--size", "176x144"]
    subprocess.run([str(FAPCODEC), *synth, "-o", str(clip), "--quiet"], check=True)
    work = tmp_path / "work"
    work.mkdir()
    results = {"head": clip_results(clip, work), "broken": clip_results(tmp_path / "no.y4m", work)}
    head = results["head"]
    assert head["frames"] == 4 and head["held_frames"] == 0
    assert 0 < head["payload_kbit_per_s"] < head["total_kbit_per_s"]
    assert head["facial_psnr_mean_db"] > 30.0  # the model coding itself
    assert results["broken"]["failure"].startswith("encode: exit 2")
    print_table(results)
    table = capsys.readouterr().out
    assert "head" in table and "broken" in table and "failed" in table
