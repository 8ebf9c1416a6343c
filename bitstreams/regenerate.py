"""Rewrite the conformance streams of bitstreams/ (``make bitstreams``; never the tests).

Each ``NAME.fapc`` was written by the encoder from a synthetic sequence; ``NAME.csv`` is
its decoded parameters, which every decoder must reproduce bit for bit, and SHA256SUMS
holds the checksums of both (``sha256sum -c SHA256SUMS``). A stream stays as it was first
written: a later encoder's choices (its steps, its analysis) change the bytes this
writes, not what a decoder must reproduce from the stream that is there, so a new
stream is added by writing all and keeping only the new files. Encoding measures the
picture's sensitivity by rendering, so this needs GL.

- ``table1``: the paper's Table 1 pair (neutral, then ten parameters changed), CIF.
- ``talking``: 30 frames of the talking head at 176x144, a refresh packet every second.
- ``talking-damaged``: ``talking`` with one bit flipped in its packet data; the expected
  parameters show the concealment (the last good values held until the next refresh).
- ``person``: version 1.1 with an ``INTR`` chunk: 6 frames of the talking head at CIF
  encoded as if it were a real person (``--texture video``: the face found and fitted,
  frame 0 the AV1 intra picture), through the whole analysis, the head adapted by its six
  proportions (``--shape proportions``).
- ``person-points``: version 1.3, ``person`` with a ``SHAP`` chunk: the feature points
  moved onto the face mesh's landmarks (``--shape features``, the default).
- ``turning``: version 1.4: 12 frames of the model's head at 176x144 rolling to 0.6 rad,
  turning to -0.45 rad and coming 350 mm closer, beyond the ranges (0.3 rad, 200 mm): the
  head's pose within its reach.
- ``person-mouth``: version 1.5: ``person`` (``--shape proportions``) for 10 frames whose
  jaw opens wide, stays open and closes again, with the ``MOUT`` chunk of the open mouth the encoder
  sends where the opening stops growing.
- ``person-surround``: version 1.6: ``person`` (``--shape proportions``) for 10 frames
  whose head moves right and back, with the ``SURR`` chunk of the reach the encoder
  measured.
- ``talking-lit``: version 1.2: ``talking`` with a light that fades and comes back (the
  gain down to 0.85, the offset up to 3 levels); its CSV has the light's two columns.
"""

from __future__ import annotations

import hashlib
from fractions import Fraction
from pathlib import Path

import numpy as np

from fapcodec.camera import Camera
from fapcodec.coding import read_stream
from fapcodec.fileio import atomic_output
from fapcodec.model import load_model
from fapcodec.params import parameter_csv_text
from fapcodec.pipeline.encoder import EncodeOptions, encode_parameter_sequence, encode_video
from fapcodec.render.renderer import Renderer
from fapcodec.scene import Scene
from fapcodec.synthesis import table1, talking
from fapcodec.video import ArrayVideo

HERE = Path(__file__).resolve().parent
FPS = Fraction(25, 2)
DAMAGED_BIT = 3  # of the middle byte of the packet data
OPENING_JAW = (0.0, 0.2, 0.5, 0.7, 0.7, 0.6, 0.6, 0.6, 0.3, 0.0)  # person-mouth's FAP 3


def main() -> None:
    model = load_model()
    layout = model.layout
    every_second = EncodeOptions(refresh_seconds=1.0)
    talking_30 = talking(layout, 30, float(FPS))
    encoded = {
        "table1": encode_parameter_sequence(model, table1(layout), FPS, (352, 288)),
        "talking": encode_parameter_sequence(model, talking_30, FPS, (176, 144), every_second),
        "person": person(model, "proportions"),
        "person-points": person(model, "features"),
        "person-mouth": person(model, "proportions", opening_mouth(layout)),
        "person-surround": person(model, "proportions", moving_head(layout), surround=True),
        "turning": encode_parameter_sequence(model, turning(layout, 12), FPS, (176, 144)),
        "talking-lit": encode_parameter_sequence(
            model, talking_30, FPS, (176, 144), every_second, light=fading_light(30)
        ),
    }
    streams = {name: result.stream for name, result in encoded.items()}
    files = {f"{name}.fapc": stream.data for name, stream in streams.items()}
    files["talking-damaged.fapc"] = flip_packet_bit(streams["talking"].data)
    for name in list(files):
        decoded = read_stream(files[name])
        shown = layout.with_light(decoded.codes_light)
        text = parameter_csv_text(shown, decoded.values(shown))
        files[name.replace(".fapc", ".csv")] = text.encode()
        damage = f", damaged frames {decoded.damage}" if decoded.damage else ""
        print(f"{name}: {len(files[name])} bytes, {decoded.header.frame_count} frames{damage}")
    sums = "".join(
        f"{hashlib.sha256(data).hexdigest()}  {name}\n" for name, data in sorted(files.items())
    )
    files["SHA256SUMS"] = sums.encode()
    for name, data in files.items():
        with atomic_output(HERE / name) as tmp:
            tmp.write_bytes(data)
    print(f"wrote {len(files)} files to {HERE}")


def person(model, shape: str, values: np.ndarray | None = None, surround: bool = False):
    """The talking head (6 frames, or ``values``) coded through the real-video path (fit,
    ``shape``, intra picture, photo), uncapped: the stream exercises the format, not the
    rate policy. Only ``values`` send pictures of the open mouth, and only with
    ``surround`` the reach (the streams of versions 1.1 to 1.5 stay as they were)."""
    scene = Scene(model, Camera.for_size(352, 288))
    sequence = talking(model.layout, 6, 12.5) if values is None else values
    with Renderer(model, scene.camera) as renderer:
        frames = [renderer.render_colour(scene.vertices(v)) for v in sequence]
    video = ArrayVideo.of(frames, FPS, "talking head")
    options = EncodeOptions(
        texture="video",
        max_payload_kbit_per_s=0,
        shape=shape,
        mouth_picture=values is not None and not surround,
        surround_reach=surround,
    )
    return encode_video(model, video, options)


def opening_mouth(layout) -> np.ndarray:
    """10 frames of the neutral head whose jaw (FAP 3) opens to 0.7, stays open and closes."""
    values = layout.zeros(len(OPENING_JAW))
    values[:, layout.fap_index(3)] = OPENING_JAW
    return values


def moving_head(layout) -> np.ndarray:
    """10 frames of the neutral head moving 15 mm right and back (a half sine)."""
    values = layout.zeros(len(OPENING_JAW))
    values[:, layout.index("tx")] = 15.0 * np.sin(np.pi * np.arange(len(OPENING_JAW)) / 9)
    return values


def turning(layout, frames: int) -> np.ndarray:
    """The neutral head rolling, turning and approaching on a raised cosine, to roll 2.0,
    yaw -1.5 (of the 0.3 rad range) and tz 350 mm at the last frame."""
    ease = (1 - np.cos(np.pi * np.arange(frames) / (frames - 1))) / 2
    values = layout.zeros(frames)
    values[:, layout.fap_index(50)] = 2.0 * ease
    values[:, layout.fap_index(49)] = -1.5 * ease
    values[:, layout.index("tz")] = 350.0 * ease
    return values


def fading_light(frames: int) -> np.ndarray:
    """(frames, 2) light_gain and light_offset: down to -0.15 and up to 3 levels midway."""
    fade = np.sin(np.pi * np.arange(frames) / (frames - 1))
    return np.stack([-0.15 * fade, 3.0 * fade], axis=1)


def flip_packet_bit(data: bytes) -> bytes:
    """``data`` with one bit flipped in the middle of its packet data (the last chunk)."""
    packet_bytes = read_stream(data).statistics.packet_bytes
    at = len(data) - 4 - packet_bytes + packet_bytes // 2
    return data[:at] + bytes([data[at] ^ (1 << DAMAGED_BIT)]) + data[at + 1 :]


if __name__ == "__main__":
    main()
