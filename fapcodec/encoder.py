"""The encoder: video -> analysis -> quantiser steps -> bitstream (orchestration only).

The analysis (``fapcodec.analysis``) estimates the parameters of every frame; the steps
come from the picture's sensitivity to each parameter (``fapcodec.render.sensitivity``)
through the rate allocation of ``fapcodec.coding.allocation``; ``fapcodec.coding`` writes
the stream. Both the analysis and the sensitivity render, so encoding needs GL.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING

import numpy as np

from fapcodec.coding import EncodedStream, StreamHeader, to_micro, write_stream
from fapcodec.coding.allocation import allocate, target_mse
from fapcodec.coding.integrity import DEFAULT_CHECK_BITS
from fapcodec.coding.quantiser import layout_columns
from fapcodec.coding.stream import MAX_REFRESH_INTERVAL, check_header
from fapcodec.errors import InputError
from fapcodec.scene import Scene

if TYPE_CHECKING:  # the tracker imports GL, loaded only once there is work
    from fapcodec.analysis.tracker import FrameReport

# Measured on the 100-frame talking head at CIF (docs/FORMAT.md, "Rate and quality"):
# 0.49 kbit/s of FAP payload and 43.4 dB decoded PSNR against the input.
DEFAULT_QUALITY_DB = 44.0
DEFAULT_REFRESH_SECONDS = 2.0


@dataclass(frozen=True)
class EncoderSettings:
    # the PSNR the quantisation error alone is predicted to leave (analysis error adds)
    quality_db: float = DEFAULT_QUALITY_DB
    refresh_seconds: float = DEFAULT_REFRESH_SECONDS
    check_bits: int = DEFAULT_CHECK_BITS


def analyse(
    scene: Scene, frames_luma: Iterable[np.ndarray], progress: Callable[[int], None] | None = None
) -> tuple[np.ndarray, list[FrameReport]]:
    """The unquantised parameter estimates of every frame, starting from neutral, and how
    the analysis of each frame went."""
    from fapcodec.analysis.tracker import AnalysisSettings, Tracker, track

    tracker = Tracker(scene, AnalysisSettings())
    return track(tracker, frames_luma, scene.layout.zeros(), progress=progress)


def encode_parameters(
    scene: Scene,
    values: np.ndarray,
    fps: Fraction,
    settings: EncoderSettings = EncoderSettings(),
    sensitivity: np.ndarray | None = None,
) -> EncodedStream:
    """Quantise and code ``values`` ((frames, parameters) in the scene's layout).

    ``sensitivity`` (per parameter, see ``image_sensitivity``) is measured by rendering
    unless given. The result holds the stream and the exact values a decoder will get.
    """
    values = np.asarray(values, dtype=float)
    _check_codable(scene, values)
    header = stream_header(scene, fps, len(values), settings)  # refuse before the work
    if sensitivity is None:
        from fapcodec.render.sensitivity import image_sensitivity

        sensitivity = image_sensitivity(scene, values)
    mse = target_mse(settings.quality_db)
    coded = allocate(values, scene.layout, sensitivity, mse, header.refresh_interval)
    micro = to_micro(values[:, layout_columns(coded, scene.layout)])
    return write_stream(dataclasses.replace(header, coded=coded), micro)


def stream_header(
    scene: Scene, fps: Fraction, frames: int, settings: EncoderSettings
) -> StreamHeader:
    """The header of a stream for ``scene``, no parameters coded yet; InputError for what
    the format cannot carry (so that a video is refused before it is analysed)."""
    header = StreamHeader(
        camera=scene.camera,
        fps=fps,
        frame_count=frames,
        model_name=scene.model.name,
        model_fingerprint=scene.model.fingerprint,
        coded=(),
        refresh_interval=refresh_interval(fps, settings.refresh_seconds),
        check_bits=settings.check_bits,
    )
    check_header(header)
    return header


def refresh_interval(fps: Fraction, seconds: float) -> int:
    """Frames between refresh packets: ``seconds`` at ``fps``, at least every frame."""
    return int(min(max(round(seconds * fps), 1), MAX_REFRESH_INTERVAL))


def _check_codable(scene: Scene, values: np.ndarray) -> None:
    if values.ndim != 2 or values.shape[1] != len(scene.layout) or not len(values):
        raise InputError("the parameter values are not frames of the model's parameters")
    if not np.all(np.isfinite(values)):
        raise InputError("the parameter values are not all finite numbers")
