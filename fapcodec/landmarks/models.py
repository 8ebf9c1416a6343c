"""The three MediaPipe networks: fetched once from the mediapipe wheel on PyPI, checked
by size and SHA-256, loaded through OpenCV's TFLite importer.

Only the wheel file is downloaded (``pip download --no-deps`` with pinned platform and
Python tags, so every machine gets the same file); mediapipe is never installed.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2

from fapcodec.errors import FapcodecError
from fapcodec.fileio import atomic_output

MEDIAPIPE_VERSION = "0.10.21"
# One wheel for every machine: pip picks by these tags, not by the running interpreter.
WHEEL_PLATFORM = "manylinux_2_28_x86_64"
WHEEL_PYTHON = "3.11"
ENV_VARIABLE = "FAPCODEC_LANDMARK_MODELS"
FETCH_COMMAND = "fapcodec fetch-models"


class LandmarkModelError(FapcodecError):
    """The landmark networks are missing or are not the files fapcodec was built for."""


@dataclass(frozen=True)
class ModelFile:
    name: str
    member: str  # path inside the wheel
    size: int
    sha256: str


DETECTOR = ModelFile(
    "face_detection_short_range.tflite",
    "mediapipe/modules/face_detection/face_detection_short_range.tflite",
    229_714,
    "bbff11cebd1eb27a1e004cae0b0e63ec8c551cbf34a4451148b4908b8db3eca8",
)
MESH = ModelFile(
    "face_landmark.tflite",
    "mediapipe/modules/face_landmark/face_landmark.tflite",
    1_242_398,
    "1055cb9d4a9ca8b8c688902a3a5194311138ba256bcc94e336d8373a5f30c814",
)
IRIS = ModelFile(
    "iris_landmark.tflite",
    "mediapipe/modules/iris_landmark/iris_landmark.tflite",
    2_640_568,
    "d1744d2a09c25f501d39eba4faff47e53ecca8852c5ce19bce8eeac39357521f",
)
MODEL_FILES = (DETECTOR, MESH, IRIS)


def models_directory() -> Path:
    """Where the networks are kept: ``$FAPCODEC_LANDMARK_MODELS``, else the user's cache
    (``$XDG_CACHE_HOME`` or ``~/.cache``) under ``fapcodec/mediapipe-<version>``."""
    given = os.environ.get(ENV_VARIABLE)
    if given:
        return Path(given).expanduser()
    cache = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(cache) / "fapcodec" / f"mediapipe-{MEDIAPIPE_VERSION}"


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _problem(model: ModelFile, data: bytes | None) -> str | None:
    """Why ``data`` is not ``model`` (None: it is)."""
    if data is None:
        return "missing"
    if len(data) != model.size:
        return f"{len(data)} bytes, not {model.size}"
    if _digest(data) != model.sha256:
        return "wrong SHA-256"
    return None


def _read(path: Path) -> bytes | None:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise LandmarkModelError(f"cannot read {path}: {exc.strerror}") from None


def model_path(model: ModelFile, directory: Path | None = None) -> Path:
    """The checked file of ``model``; LandmarkModelError naming the fetch command when
    it is missing or corrupt."""
    path = (directory or models_directory()) / model.name
    problem = _problem(model, _read(path))
    if problem:
        raise LandmarkModelError(
            f"landmark model {path} is {problem}; run '{FETCH_COMMAND}' "
            f"(or set {ENV_VARIABLE} to a directory holding it)"
        )
    return path


def load_net(model: ModelFile, directory: Path | None = None) -> cv2.dnn.Net:
    """``model`` loaded by OpenCV's TFLite importer, after its checks."""
    return cv2.dnn.readNetFromTFLite(str(model_path(model, directory)))


def missing_models(directory: Path | None = None) -> list[ModelFile]:
    """The networks not (correctly) in ``directory``."""
    directory = directory or models_directory()
    return [m for m in MODEL_FILES if _problem(m, _read(directory / m.name))]


def download_wheel(destination: Path) -> Path:
    """The pinned mediapipe wheel downloaded by pip into ``destination`` (no
    dependencies resolved, nothing installed)."""
    command = [
        sys.executable,
        "-m",
        "pip",
        "download",
        f"mediapipe=={MEDIAPIPE_VERSION}",
        "--no-deps",
        "--only-binary=:all:",
        "--platform",
        WHEEL_PLATFORM,
        "--python-version",
        WHEEL_PYTHON,
        "--quiet",
        "-d",
        str(destination),
    ]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    wheels = sorted(destination.glob(f"mediapipe-{MEDIAPIPE_VERSION}-*.whl"))
    if done.returncode != 0 or len(wheels) != 1:
        lines = [line for line in done.stderr.splitlines() if line.strip()]
        reason = lines[-1].strip() if lines else f"exit code {done.returncode}"
        raise LandmarkModelError(f"pip could not download mediapipe=={MEDIAPIPE_VERSION}: {reason}")
    return wheels[0]


def extract_models(wheel: Path, directory: Path) -> None:
    """The three networks from ``wheel`` checked and written (each atomically) into
    ``directory``; nothing is written unless all three check."""
    try:
        with zipfile.ZipFile(wheel) as archive:
            names = set(archive.namelist())
            found = {m.name: archive.read(m.member) for m in MODEL_FILES if m.member in names}
    except (OSError, zipfile.BadZipFile) as exc:
        raise LandmarkModelError(f"{wheel} is not a readable wheel: {exc}") from None
    for model in MODEL_FILES:
        problem = _problem(model, found.get(model.name))
        if problem:
            raise LandmarkModelError(f"{wheel}: {model.member} is {problem}")
    directory.mkdir(parents=True, exist_ok=True)
    for model in MODEL_FILES:
        with atomic_output(directory / model.name) as tmp:
            tmp.write_bytes(found[model.name])


def fetch_models(
    directory: Path | None = None,
    wheel: Path | None = None,
    log: Callable[[str], None] = lambda _line: None,
) -> Path:
    """Make sure the checked networks are in ``directory`` (default
    :func:`models_directory`): taken from ``wheel`` if given, else from the mediapipe
    wheel pip downloads into a temporary directory. Returns the directory."""
    directory = Path(directory or models_directory())
    if not missing_models(directory):
        log(f"landmark models present in {directory}")
        return directory
    if wheel is not None:
        extract_models(Path(wheel), directory)
    else:
        with tempfile.TemporaryDirectory(prefix="fapcodec-mediapipe-") as tmp:
            log(f"downloading mediapipe=={MEDIAPIPE_VERSION} ({WHEEL_PLATFORM}) with pip")
            extract_models(download_wheel(Path(tmp)), directory)
    log(f"landmark models written to {directory}")
    return directory
