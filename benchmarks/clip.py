"""``make bench CLIP=path``: a real clip, conformed to CIF 12.5 Hz, through fapcodec's CLI.

The clip is conformed by ``fapcodec.video.open_video(path, fps, size)``, as ``fapcodec
encode --fps 12.5`` would read it: a centre crop to 11:9, scaling to 352x288 and a
resampling to 12.5 Hz by timestamps, as the reference experiment did (../shared/clips/README;
fapcodec shows each instant's latest frame where ffmpeg's ``fps`` filter takes the nearest).
The classic codecs and fapcodec code the very same frames: fapcodec gets them as a y4m
through ``fapcodec encode``, is decoded with ``fapcodec decode`` to a y4m, and is measured
on it.
"""

from __future__ import annotations

import contextlib
import itertools
import subprocess
import sys
import time
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from benchmarks.classic import Planes
from fapcodec.coding import read_stream_file
from fapcodec.coding.statistics import stream_statistics
from fapcodec.errors import FapcodecError
from fapcodec.quality import mean_psnr, psnr
from fapcodec.video import CIF, Y4MWriter, open_video

FPS = Fraction(25, 2)
FAPCODEC = Path(sys.executable).with_name("fapcodec")
CLI_TIMEOUT_SECONDS = 3600


def conform(path: Path, max_frames: int) -> list[Planes]:
    """The first ``max_frames`` frames of ``path`` at CIF and 12.5 Hz, as 4:2:0 planes."""
    return list(itertools.islice(open_video(path, fps=FPS, size=CIF).frames_yuv(), max_frames))


@dataclass(frozen=True)
class Measured:
    returncode: int | None  # None: killed after CLI_TIMEOUT_SECONDS
    output: str  # stdout and stderr
    peak_rss_kib: int


def run_measured(command: list[str], log: Path) -> Measured:
    """Run ``command`` and sample its peak resident memory (VmHWM of /proc/PID/status).

    Not ``getrusage(RUSAGE_CHILDREN)``: Linux carries a child's pre-exec resident size
    (here the whole bench process) into its ru_maxrss, which would hide the CLI's own.
    """
    peak, deadline = 0, time.monotonic() + CLI_TIMEOUT_SECONDS
    with log.open("w+") as output:
        process = subprocess.Popen(command, stdout=output, stderr=subprocess.STDOUT)
        status = Path(f"/proc/{process.pid}/status")
        while process.poll() is None:
            if time.monotonic() > deadline:
                process.kill()
                process.wait()
                return Measured(None, "", peak)
            with contextlib.suppress(OSError, StopIteration):
                line = next(x for x in status.read_text().splitlines() if x.startswith("VmHWM"))
                peak = max(peak, int(line.split()[1]))
            time.sleep(0.1)
        output.seek(0)
        return Measured(process.returncode, output.read(), peak)


def fapcodec_on_clip(frames: list[Planes], face: np.ndarray, workdir: Path) -> dict:
    """Encode and decode ``frames`` with the CLI; figures, or ``{"failure": reason}``."""
    source = workdir / "clip.y4m"
    with Y4MWriter(source, *CIF, FPS) as writer:
        for Y, U, V in frames:
            writer.write_yuv(Y, U, V)
    stream_path, decoded_path = workdir / "clip.fapc", workdir / "decoded.y4m"
    results: dict = {}
    for step, command in (
        ("encode", ["encode", str(source), "-o", str(stream_path)]),
        ("decode", ["decode", str(stream_path), "-o", str(decoded_path)]),
    ):
        start = time.perf_counter()
        run = run_measured([str(FAPCODEC), *command, "--quiet"], workdir / f"{step}.log")
        if run.returncode is None:
            return {"failure": f"{step} took more than {CLI_TIMEOUT_SECONDS} s"}
        if run.returncode != 0:
            lines = run.output.strip().splitlines() or ["no message"]
            return {"failure": f"{step}: exit {run.returncode}, {lines[-1]}"}
        results[f"{step}_frames_per_second"] = len(frames) / (time.perf_counter() - start)
        results[f"{step}_peak_rss_mib"] = run.peak_rss_kib / 1024
    try:
        stats = stream_statistics(read_stream_file(stream_path))
        decoded = list(open_video(decoded_path).frames_luma())
    except FapcodecError as error:
        return {"failure": str(error)}
    if len(decoded) != len(frames):
        return {"failure": f"decoded {len(decoded)} of {len(frames)} frames"}
    full = [psnr(Y, d) for (Y, _, _), d in zip(frames, decoded, strict=True)]
    facial = [psnr(Y, d, face) for (Y, _, _), d in zip(frames, decoded, strict=True)]
    return {
        **results,
        "payload_kbit_per_s": stats["payload_kbit_per_s"],
        "total_kbit_per_s": stats["total_kbit_per_s"],
        "psnr_mean_db": mean_psnr(full),
        "facial_psnr_mean_db": mean_psnr(facial),
    }
