"""How far new pictures of the person could take the decoded face (``python -m
benchmarks.retexture STREAMS``): a bound, not a codec.

For every clip with a stream ``STREAMS/<clip>.fapc`` (``make bench-real STREAMS=dir``
keeps them), the stream is decoded as it is and decoded again with the person's photo and
the surround re-taken every K frames from the reference's own frame, uncoded, mapped onto
the model at that frame's decoded parameters (as ``INTR`` maps frame 0): from frame k on
the decoder shows the reference's frame k moved by the model, as if a perfect picture
had been sent at no cost. The light is taken relative to frame k's. Pictures of the open
mouth sent before a re-take are dropped with the old photo (the new one shows the mouth
as frame k has it). Each variant is measured on ``make bench-real``'s yardstick
(``benchmarks.yardstick``); what the stream does not reach with a free perfect picture
every K frames, no picture sent every K frames at any rate reaches with this model.
Writes ``benchmarks/results/retexture.json``; ``make docs-figures`` renders it beside
x265's and AV1's figures of ``real_video.json``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from benchmarks.clip import FPS
from benchmarks.real_video import DEFAULT_CLIPS, RESULTS, VIDEO_SUFFIXES
from benchmarks.yardstick import measure_videos
from fapcodec.errors import InputError
from fapcodec.facial_area import face_box
from fapcodec.model import HeadModel, load_model
from fapcodec.pipeline.decoder import decoded_scene, open_stream
from fapcodec.render.appearance import photo_from_frame
from fapcodec.render.renderer import Renderer
from fapcodec.video import CIF, open_video, rgb_to_yuv420
from fapcodec.video.colour import lit

# frames between re-takes: 0.4 s and 2 s at 12.5 Hz (the stream's refresh interval)
EVERY = (5, 25)
STREAM = "stream"


def retaken_lumas(stream, model: HeadModel, frames_rgb: list[np.ndarray], every: int):
    """The decoded lumas of ``stream`` with the photo and surround re-taken from
    ``frames_rgb`` (the reference, RGB) every ``every`` frames (0: never)."""
    shown = decoded_scene(stream, model)
    rows = list(zip(stream.values(model.layout), stream.light(), strict=True))
    renderer = shown.renderer()
    taken_light = None  # the light of the frame the photo was re-taken from
    try:
        for t, (row, (gain, offset)) in enumerate(rows):
            if every and t and t % every == 0:
                renderer.release()
                photo = photo_from_frame(shown.scene, row, frames_rgb[t])
                renderer = Renderer(
                    model,
                    shown.scene.camera,
                    photo=photo,
                    backdrop=frames_rgb[t],
                    surround_reach=shown.surround_reach,
                )
                taken_light = (gain, offset)
            elif taken_light is None:
                shown.before_frame(renderer, t)
            if taken_light is not None:
                # luma g Y0 + o, with frame k's g_k Y0 + o_k as the picture
                relative = gain / taken_light[0]
                gain, offset = relative, offset - taken_light[1] * relative
            colour = renderer.render_colour(shown.scene.vertices(row))
            yield rgb_to_yuv420(lit(colour, gain, offset))[0]
    finally:
        renderer.release()


def clip_figures(clip: Path, stream_path: Path, model: HeadModel) -> dict:
    """The yardstick's figures of the stream and of each re-taken variant on ``clip``."""
    stream = open_stream(stream_path, model)
    frames = list(open_video(clip, fps=FPS, size=CIF).frames_rgb())
    if len(frames) != stream.header.frame_count:
        raise InputError(
            f"{stream_path}: {stream.header.frame_count} frames, the clip {len(frames)}"
        )
    lumas = [rgb_to_yuv420(f)[0] for f in frames]
    x0, y0, x1, y1 = face_box(lumas[0])
    box = np.zeros(lumas[0].shape, bool)
    box[y0:y1, x0:x1] = True
    variants = {STREAM: 0, **{f"every {k}": k for k in EVERY}}

    def decoded() -> Iterator[dict[str, np.ndarray]]:
        streams = {name: retaken_lumas(stream, model, frames, k) for name, k in variants.items()}
        for _ in lumas:
            yield {name: next(s) for name, s in streams.items()}

    videos = measure_videos(lumas, decoded(), box)["videos"]
    keep = ("facial_psnr_db", "psnr_db", "changed_gain_over_floor_db")
    return {
        "frames": len(lumas),
        **{name: {k: videos[name][k] for k in keep} for name in ["floor", *variants]},
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.retexture", description=__doc__)
    parser.add_argument("streams", type=Path, help="directory of <clip>.fapc")
    parser.add_argument("--clips", type=Path, default=DEFAULT_CLIPS, help="directory of clips")
    parser.add_argument("--results", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    model = load_model()
    clips = sorted(p for p in args.clips.glob("*") if p.suffix.lower() in VIDEO_SUFFIXES)
    results = {}
    for clip in clips:
        stream = args.streams / f"{clip.stem}.fapc"
        if not stream.is_file():
            continue
        results[clip.stem] = figures = clip_figures(clip, stream, model)
        cells = ", ".join(
            f"{name} {figures[name]['facial_psnr_db']:.2f} dB "
            f"(+{figures[name]['changed_gain_over_floor_db']:.1f})"
            for name in (STREAM, *(f"every {k}" for k in EVERY))
        )
        print(f"{clip.stem}: face box {cells}", flush=True)
    if not results:
        raise SystemExit(f"no streams <clip>.fapc in {args.streams} for the clips of {args.clips}")
    args.results.mkdir(parents=True, exist_ok=True)
    (args.results / "retexture.json").write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
