"""The encoder: video -> analysis -> quantiser steps -> bitstream.

:func:`encode_video` and :func:`encode_parameter_sequence` are the whole pipeline, policy
included (the real-video payload cap). The analysis (``fapcodec.analysis``) estimates the
parameters of every frame; the steps come from the picture's sensitivity to each parameter
(``fapcodec.pipeline.sensitivity``) through the rate allocation of
``fapcodec.coding.allocation``; ``fapcodec.coding`` writes the stream. Both the analysis and
the sensitivity render, so encoding needs GL.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from fapcodec.analysis.estimator import FrameEstimator, FrameReport
from fapcodec.analysis.feature_shape import feature_targets, fit_feature_points
from fapcodec.analysis.first_frame import (
    INIT_POINTS_HINT,
    FacePoints,
    FirstFrameFit,
    detect_face_points,
    fit_first_frame,
)
from fapcodec.analysis.landmark_points import LandmarkLocator, as_rgb, count_faces
from fapcodec.analysis.landmark_rows import LandmarkObserver, last_face_points
from fapcodec.analysis.presets import (
    DEFAULT_PRESET,
    SENSITIVITY_FRAMES,
    check_preset,
    preset_settings,
)
from fapcodec.analysis.pyramid import check_analysable, levels_for_face
from fapcodec.analysis.reacquire import Reacquirer
from fapcodec.analysis.sequence import track
from fapcodec.analysis.settings import REAL_VIDEO_SETTINGS, AnalysisSettings
from fapcodec.camera import Camera
from fapcodec.coding import EncodedStream, StreamHeader, to_micro, write_stream
from fapcodec.coding.allocation import Candidates, target_mse
from fapcodec.coding.header import MAX_REFRESH_INTERVAL, check_header
from fapcodec.coding.integrity import DEFAULT_CHECK_BITS
from fapcodec.coding.intra import IntraPicture, mapping_offsets
from fapcodec.coding.mouth import MouthPicture
from fapcodec.coding.quantiser import layout_columns, parameter_id
from fapcodec.coding.statistics import stream_statistics
from fapcodec.coding.stream import with_surround_reach
from fapcodec.errors import InputError
from fapcodec.landmarks import FaceLandmarker
from fapcodec.model import HeadModel
from fapcodec.model.shape import Shape
from fapcodec.pipeline.decoder import decoded_shape
from fapcodec.pipeline.mouth import MouthWatch
from fapcodec.pipeline.sensitivity import SAMPLE_FRAMES, image_sensitivity
from fapcodec.pipeline.surround_reach import measured_reach, reach_thousandths
from fapcodec.quality import psnr
from fapcodec.render.appearance import Photo, photographed_scene
from fapcodec.render.renderer import Renderer
from fapcodec.scene import Scene
from fapcodec.video import Video
from fapcodec.video.colour import rgb_to_luma
from fapcodec.video.still import DEFAULT_INTRA_CRF, decode_picture, encode_picture

# The PSNR the quantisation error alone may leave (docs/FORMAT.md, "Rate and quality",
# gives the rate it costs). The same for a real face, although the analysis matches it far
# less closely: the analysis' error adds to the quantiser's rather than hiding it
DEFAULT_QUALITY_DB = 44.0
DEFAULT_REFRESH_SECONDS = 2.0
# A real video's FAP payload is capped at this (the paper's 0.57 kbit/s, rounded down)
REAL_VIDEO_MAX_PAYLOAD = 0.5
QUALITY_STEP_DB, MIN_QUALITY_DB = 1.0, 20.0
TEXTURES = ("auto", "model", "video")
# what finds the face: the default measures better on the clips of ../shared/clips
# (docs/ANALYSIS.md, "Real video")
FACE_POINTS = ("haar", "mesh")
# how the generic head is made the person's (start_analysis)
SHAPES = ("features", "proportions")
# frame 0 this close to the generic head's render (luma PSNR inside its silhouette) is a
# synthetic video of the model itself: such a frame differs from the render only by the
# fit's small error, while any real face's shape, skin and light differ from the generic
# head's across the whole silhouette
SHOWS_MODEL_DB = 30.0


@dataclass(frozen=True)
class EncoderSettings:
    # the PSNR the quantisation error alone is predicted to leave (analysis error adds)
    quality_db: float = DEFAULT_QUALITY_DB
    refresh_seconds: float = DEFAULT_REFRESH_SECONDS
    check_bits: int = DEFAULT_CHECK_BITS
    # a cap on the FAP payload: the quality is lowered in steps of QUALITY_STEP_DB until
    # the stream fits (None: no cap)
    max_payload_kbit_per_s: float | None = None


@dataclass
class AnalysisStart:
    """Where the analysis of a video starts: the scene (the generic or the adapted head and
    the camera), the first frame's parameters and, for a real video, the person's photo,
    the backdrop and the intra picture that carries both to the decoder."""

    scene: Scene
    initial: np.ndarray
    photo: Photo | None = None
    backdrop: np.ndarray | None = None
    intra: IntraPicture | None = None
    fit: FirstFrameFit | None = None  # how frame 0 was fitted, when it was
    face: int = 0  # which face is coded: the face-th largest at frame 0
    faces: int = 0  # how many faces the face mesh's detector found in frame 0
    face_points: str = "haar"  # what finds the face in frame 0 and again later

    @contextlib.contextmanager
    def pictures(self) -> Iterator[Callable[[np.ndarray], np.ndarray]]:
        """While open: parameters -> the decoder's RGB picture of the head at them, over
        the backdrop (what the landmark rows measure the lid gain on)."""
        camera = self.scene.camera
        with Renderer(
            self.scene.model, camera, photo=self.photo, backdrop=self.backdrop
        ) as renderer:
            yield lambda params: renderer.render_colour(self.scene.vertices(params))

    @property
    def settings(self) -> AnalysisSettings:
        """The analysis settings that suit the video: tuned for real faces with a photo."""
        if self.photo is None:
            return AnalysisSettings()
        if self.fit is None:
            return REAL_VIDEO_SETTINGS
        camera = self.scene.camera
        levels = levels_for_face(camera.width, camera.height, self.fit.face_width)
        return dataclasses.replace(REAL_VIDEO_SETTINGS, levels=levels)

    @property
    def texture(self) -> str:
        return "model" if self.photo is None else "video"


def start_analysis(
    model: HeadModel,
    first_rgb: np.ndarray,
    texture: str = "auto",
    initial: np.ndarray | None = None,
    init_points: FacePoints | None = None,
    intra_crf: int = DEFAULT_INTRA_CRF,
    face: int = 0,
    face_points: str = "haar",
    shape: str = "features",
) -> AnalysisStart:
    """Prepare the analysis of a video whose first frame is ``first_rgb``.

    ``texture``: "model" renders the generic head with its own texture (synthetic video
    of the model, started from ``initial`` or neutral); "video" fits the head to the
    person (from ``init_points`` or detected, unless ``initial`` is given) and maps frame
    0 onto it; "auto" takes "model" when frame 0 shows the generic head itself at the
    start parameters, else "video". ``face_points``: "haar" finds the face with OpenCV's
    Haar cascades (the largest face), "mesh" with the face mesh (``fapcodec.landmarks``),
    which also fits the head's pitch and yaw, centres the camera on the face and, of
    several faces, fits and follows the ``face``-th largest (0: the largest). ``shape``:
    "proportions" adapts the generic head by the six shape parameters alone, "features"
    (the default) also moves its feature points onto frame 0's landmarks
    (``fapcodec.analysis.feature_shape``).
    """
    height, width = first_rgb.shape[:2]
    start = model.layout.zeros() if initial is None else np.asarray(initial, dtype=float)
    scene = Scene(model, Camera.for_size(width, height))
    if texture == "auto":
        texture = "video" if init_points is not None else "model"
        if init_points is None and not shows_model(scene, start, first_rgb):
            texture = "video"
    if texture == "model":
        return AnalysisStart(scene, start)
    if texture != "video":
        raise InputError(f"texture '{texture}' is not one of {', '.join(TEXTURES)}")
    if face_points not in FACE_POINTS:
        raise InputError(
            f"face points '{face_points}' are not one of {', '.join(FACE_POINTS)}",
            options=("face_points",),
        )
    if face and face_points != "mesh":
        raise InputError(
            "a face other than the largest is chosen by the face mesh",
            options=("face", "face_points"),
        )
    if shape not in SHAPES:
        raise InputError(f"shape '{shape}' is not one of {', '.join(SHAPES)}", options=("shape",))
    fit, faces = None, 0
    camera, adaptation = scene.camera, Shape()
    if initial is None:
        points = init_points
        if face_points == "mesh":
            faces = count_faces(first_rgb)
            if init_points is None and face and face >= faces:
                raise InputError(
                    f"the first frame shows {faces} faces, so there is no face {face} "
                    "(0 is the largest)",
                    options=("face",),
                )
            # Haar's cascades where the mesh finds no face
            points = points or LandmarkLocator(face)(first_rgb)
        if points is None and face == 0:
            points = detect_face_points(first_rgb)
        if points is None:
            raise InputError(
                f"no face found in the first frame; {INIT_POINTS_HINT}", options=("init_points",)
            )
        fit = fit_first_frame(model, width, height, points)
        camera, adaptation, start = fit.camera, fit.shape, fit.params
        landmarks = FaceLandmarker(face=face)(as_rgb(first_rgb)) if shape == "features" else None
        if landmarks is not None:
            targets = feature_targets(model, camera, landmarks)
            adaptation = fit_feature_points(model, camera, adaptation, start, targets)
    picture = encode_picture(first_rgb, intra_crf)
    intra = IntraPicture.create(adaptation.values, adaptation.points, start, model.layout, picture)
    # the analysis sees what the decoder will: the decoded picture, the mapping in micro-units
    decoded = decode_picture(picture, width, height)
    mapping = intra.mapping_values(model.layout)
    scene, photo = photographed_scene(model, camera, decoded_shape(intra), mapping, decoded)
    return AnalysisStart(scene, mapping, photo, decoded, intra, fit, face, faces, face_points)


def shows_model(scene: Scene, params: np.ndarray, rgb: np.ndarray) -> bool:
    """Whether ``rgb`` shows the generic head itself at ``params`` (a synthetic video)."""
    with Renderer(scene.model, scene.camera) as renderer:
        frame = renderer.render(scene.vertices(params))
    similarity = psnr(rgb_to_luma(frame.colour_uint8()), rgb_to_luma(rgb), frame.silhouette)
    return bool(similarity >= SHOWS_MODEL_DB)


def analyse(
    start: AnalysisStart,
    frames_luma: Iterable[np.ndarray],
    progress: Callable[[int], None] | None = None,
    settings: AnalysisSettings | None = None,
    mouth: MouthWatch | None = None,
) -> tuple[np.ndarray, list[FrameReport]]:
    """The unquantised parameter estimates of every frame and how the analysis of each
    frame went (``settings``: default those of ``start``); with a ``mouth`` watch (a real
    video), the picture of the open mouth is taken on the way and shown from then on.

    In a real video frame 0 is the intra picture itself, mapped onto the model at
    ``start.initial``: it is not estimated (the estimate could only move away from the
    mapping it defines)."""
    settings = settings or start.settings
    tracker = FrameEstimator(start.scene, settings, start.photo, start.backdrop)
    frames = iter(frames_luma)
    if start.photo is None:
        return track(tracker, frames, start.initial, progress=progress)
    first = next(frames, None)
    if first is None:
        raise InputError("the video holds no frames")
    if progress:
        progress(1)
    observer = None
    if settings.landmark_rows:
        with start.pictures() as render:
            observer = LandmarkObserver(start.scene, start.initial, first, start.face, render)
        locate = last_face_points(observer)
    elif start.face_points == "mesh":
        locate = LandmarkLocator(start.face)
    else:
        locate = detect_face_points
    reacquirer = Reacquirer(start.scene, start.initial, locate)
    after_frame = None if mouth is None else mouth.watching(tracker)
    values, reports = track(
        tracker, frames, start.initial, progress, reacquirer, observer, after_frame
    )
    values = np.vstack([start.initial[None], values.reshape(-1, len(start.initial))])
    return values, [FrameReport(estimated=False), *reports]


def light_of(reports: Iterable[FrameReport]) -> np.ndarray:
    """(frames, 2): the light the analysis found in each frame, as a stream codes it
    (``light_gain`` = gain - 1, ``light_offset`` in levels; fapcodec.params)."""
    return np.array([(r.gain - 1.0, r.offset) for r in reports], dtype=float).reshape(-1, 2)


def encode_parameters(
    scene: Scene,
    values: np.ndarray,
    fps: Fraction,
    settings: EncoderSettings = EncoderSettings(),
    sensitivity: np.ndarray | None = None,
    intra: IntraPicture | None = None,
    light: np.ndarray | None = None,
    preset: str | None = None,
    mouths: Sequence[MouthPicture] = (),
) -> EncodedStream:
    """Quantise and code ``values`` ((frames, parameters) in the scene's layout), with the
    intra picture of a real video, the light of every frame (:func:`light_of`) and the
    pictures of the open mouth if given; the allocation codes the light only where it
    pays. ``preset``: the analysis preset the stream names (None: it names none), which
    also sets at how many frames the sensitivities are measured (SENSITIVITY_FRAMES).

    ``sensitivity`` (per parameter, see ``image_sensitivity``) is measured by rendering
    unless given. The result holds the stream and the exact values a decoder will get.
    """
    values = np.asarray(values, dtype=float)
    _check_codable(scene, values)
    header = stream_header(scene, fps, len(values), settings)  # refuse before the work
    layout = scene.layout
    if sensitivity is None:
        # a parameter whose coded values are all 0 costs no picture error at any step
        coded_values = mapping_offsets(
            to_micro(values), [parameter_id(c) for c in layout.columns], intra
        )
        sensitivity = image_sensitivity(
            scene,
            values,
            SENSITIVITY_FRAMES.get(preset, SAMPLE_FRAMES),
            wanted=np.any(coded_values != 0, axis=0),
        )
    if light is not None:
        light = np.asarray(light, dtype=float)
        if light.shape != (len(values), 2) or not np.all(np.isfinite(light)):
            raise InputError("the light is not two finite numbers for every frame")
        layout = layout.with_light()
        values = np.hstack([values, light])
        sensitivity = np.concatenate([sensitivity, _light_sensitivity(scene, values, intra)])
    micro = to_micro(values)
    offsets = mapping_offsets(micro, [parameter_id(c) for c in layout.columns], intra)
    quality = settings.quality_db
    candidates = Candidates(offsets, layout, header.refresh_interval)
    while True:
        coded = candidates.allocate(sensitivity, target_mse(quality))
        columns = layout_columns(coded, layout)
        stream = write_stream(
            dataclasses.replace(header, coded=coded), micro[:, columns], intra, preset, mouths
        )
        cap = settings.max_payload_kbit_per_s
        if cap is None or quality <= MIN_QUALITY_DB or payload_kbit_per_s(stream) <= cap:
            return stream
        quality -= QUALITY_STEP_DB


def _light_sensitivity(scene: Scene, values: np.ndarray, intra: IntraPicture | None):
    """The mean squared luma change per unit squared of the light's gain (the picture's
    mean squared luma: the gain scales it) and offset (1: every pixel moves by it), on the
    intra picture or else the model's render of frame 0."""
    camera = scene.camera
    if intra is not None:
        rgb = decode_picture(intra.picture, camera.width, camera.height)
    else:
        with Renderer(scene.model, camera) as renderer:
            rgb = renderer.render_colour(scene.vertices(values[0, : len(scene.layout)]))
    luma = rgb_to_luma(rgb).astype(np.float64)
    return np.array([float(np.mean(luma**2)), 1.0])


def payload_kbit_per_s(stream: EncodedStream) -> float:
    """The FAP payload of a stream written by this encoder (as ``fapcodec info`` counts it)."""
    return stream_statistics(stream)["payload_kbit_per_s"]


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


@dataclass(frozen=True)
class EncodeOptions:
    """What the user of an encode chooses; None leaves the choice to the encoder's policy.

    ``max_payload_kbit_per_s``: None caps a real video's FAP payload at
    REAL_VIDEO_MAX_PAYLOAD and leaves video of the model uncapped; 0 caps nothing."""

    quality_db: float | None = None
    max_payload_kbit_per_s: float | None = None
    refresh_seconds: float = DEFAULT_REFRESH_SECONDS
    texture: str = "auto"
    init_points: FacePoints | None = None
    intra_crf: int = DEFAULT_INTRA_CRF
    face: int = 0  # of several faces in frame 0, the face-th largest (0: the largest)
    face_points: str = "haar"  # or "mesh" (start_analysis)
    shape: str = "features"  # or "proportions" (start_analysis)
    preset: str = DEFAULT_PRESET  # the analysis' (fapcodec.analysis.presets)
    # a real video sends pictures of the open mouth (fapcodec.pipeline.mouth)
    mouth_picture: bool = True
    # ... and the surround's reach it measured (fapcodec.pipeline.surround_reach)
    surround_reach: bool = True

    def encoder_settings(self, real_video: bool) -> EncoderSettings:
        cap = self.max_payload_kbit_per_s
        if cap is None and real_video:
            cap = REAL_VIDEO_MAX_PAYLOAD
        return EncoderSettings(
            quality_db=DEFAULT_QUALITY_DB if self.quality_db is None else self.quality_db,
            refresh_seconds=self.refresh_seconds,
            max_payload_kbit_per_s=cap or None,
        )


@dataclass
class EncodedVideo:
    """An encode's result: the stream, the unquantised values it codes, how the analysis of
    each frame went (empty for a parameter sequence) and the settings the policy chose."""

    stream: EncodedStream
    values: np.ndarray  # (frames, parameters) in the scene's layout
    reports: list[FrameReport]
    scene: Scene
    fps: Fraction
    settings: EncoderSettings
    faces: int = 0  # how many faces frame 0 shows (a fitted real video)
    face: int = 0  # which of them was coded (0: the largest)

    @property
    def payload_kbit_per_s(self) -> float:
        return payload_kbit_per_s(self.stream)

    @property
    def over_cap(self) -> bool:
        """Whether the payload stayed above the cap even at the lowest quality."""
        cap = self.settings.max_payload_kbit_per_s
        return cap is not None and self.payload_kbit_per_s > cap


def encode_video(
    model: HeadModel,
    video: Video,
    options: EncodeOptions = EncodeOptions(),
    progress: Callable[[int], None] | None = None,
) -> EncodedVideo:
    """Analyse every frame of ``video`` and code the estimates (``progress(frames)`` as the
    analysis goes). A real person is fitted in frame 0, which the stream carries as its
    intra picture; the payload cap of a real video applies unless ``options`` sets one."""
    check_analysable(*video.stored_size, video.path)
    check_preset(options.preset)  # before the work
    scene = Scene(model, Camera.for_size(video.width, video.height))
    stream_header(scene, video.fps, video.frame_count, options.encoder_settings(False))
    start = start_analysis(
        model,
        video.first_frame_rgb(),
        options.texture,
        init_points=options.init_points,
        intra_crf=options.intra_crf,
        face=options.face,
        face_points=options.face_points,
        shape=options.shape,
    )
    settings = options.encoder_settings(real_video=start.photo is not None)
    analysis = preset_settings(start.settings, options.preset)
    watch = None
    if start.photo is not None and options.mouth_picture:
        watch = MouthWatch(start.scene, start.photo, video, options.intra_crf)
    with watch or contextlib.nullcontext():
        values, reports = analyse(start, video.frames_luma(), progress, analysis, watch)
    stream = encode_parameters(
        start.scene,
        values,
        video.fps,
        settings,
        intra=start.intra,
        light=light_of(reports),
        preset=options.preset,
        mouths=() if watch is None else watch.pictures,
    )
    if start.photo is not None and options.surround_reach:
        reach = measured_reach(stream, model, video.frames_luma())
        if reach is not None:
            stream = with_surround_reach(stream, reach_thousandths(reach))
    return EncodedVideo(
        stream, values, reports, start.scene, video.fps, settings, start.faces, start.face
    )


def encode_parameter_sequence(
    model: HeadModel,
    values: np.ndarray,
    fps: Fraction,
    size: tuple[int, int],
    options: EncodeOptions = EncodeOptions(),
    light: np.ndarray | None = None,
) -> EncodedVideo:
    """Code a parameter sequence ((frames, parameters) in the model's layout) as it is, for
    a ``size`` picture of the model at ``fps``, with the light of each frame if given
    (:func:`light_of`): no analysis."""
    scene = Scene(model, Camera.for_size(*size))
    settings = options.encoder_settings(real_video=False)
    stream = encode_parameters(scene, values, fps, settings, light=light)
    return EncodedVideo(stream, np.asarray(values, float), [], scene, Fraction(fps), settings)
