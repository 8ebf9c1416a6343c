"""Loading, validating and fingerprinting the head model's data (schema: docs/MODEL.md)."""

from __future__ import annotations

import functools
import hashlib
import importlib.resources
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from fapcodec.errors import ModelError
from fapcodec.model.fapu import FAPU_FEATURE_POINTS, compute_fapus
from fapcodec.model.subdivision import MeshTopology, SplineBasis, spline_basis
from fapcodec.params import FAPS, HEAD_ROTATION_FAPS, ParameterLayout

MODEL_FORMAT = "fapcodec-head-model"
MODEL_VERSION = 1
MODEL_ENV = "FAPCODEC_MODEL_DIR"
DEFAULT_MODEL = "generic"
# The FAPUs, the head rotation pivot and the jaw need these.
REQUIRED_FEATURE_POINTS = (*FAPU_FEATURE_POINTS, "2.1", "7.1")
MAX_CONTROL_POINTS = 100_000


@dataclass(frozen=True)
class Rotation:
    """Points ``indices`` rotate about ``axis`` through ``pivot`` by ``rates`` rad per unit."""

    pivot: np.ndarray
    axis: np.ndarray
    indices: np.ndarray
    rates: np.ndarray


@dataclass(frozen=True)
class FapTable:
    """How one FAP moves the control points (eq. 5): per unit of the FAP, translations in
    FAPU (a multiple of the FAP's unit length) and rotations in radians."""

    fap: int
    translation_indices: np.ndarray
    translations: np.ndarray  # (k, 3), in FAPU per FAP unit
    rotations: tuple[Rotation, ...]


@dataclass(frozen=True)
class HeadModel:
    """The generic head: control mesh, objects, feature points, FAP tables and texture."""

    name: str
    directory: Path
    fingerprint: str  # sha256 over head.json and the texture file, hex
    control_points: np.ndarray  # (C, 3) mm, model frame
    texture_coordinates: np.ndarray  # (C, 2) in [0, 1], t = 0 at the texture's top row
    triangles: np.ndarray  # (T, 3) control triangles of every object, 0-based
    triangle_object: np.ndarray  # (T,) index into object_names
    object_names: tuple[str, ...]
    feature_points: dict[str, int]
    fap_tables: dict[int, FapTable]
    texture: np.ndarray = field(repr=False)  # (H, W, 3) uint8 RGB
    subdivision_levels: int = 2

    @functools.cached_property
    def basis(self) -> SplineBasis:
        """``N`` of eq. (1) and the rendered triangles, computed once."""
        return spline_basis(self.triangles, len(self.control_points), self.subdivision_levels)

    @functools.cached_property
    def layout(self) -> ParameterLayout:
        return ParameterLayout(sorted(self.fap_tables))

    @functools.cached_property
    def neutral_vertices(self) -> np.ndarray:
        return self.basis.N @ self.control_points

    def feature_positions(self, vertices: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Feature points on the surface: rendered vertex ``i`` is the limit of control ``i``."""
        v = self.neutral_vertices if vertices is None else vertices
        return {name: v[index] for name, index in self.feature_points.items()}

    @functools.cached_property
    def fapus(self) -> dict[str, float]:
        return compute_fapus(self.feature_positions())

    @functools.cached_property
    def rendered_object(self) -> np.ndarray:
        """Object index of each rendered triangle."""
        return self.triangle_object[self.basis.patch]

    @property
    def neck_pivot(self) -> np.ndarray:
        return self.control_points[self.feature_points["7.1"]]


def model_directory(path: Path | str | None = None) -> Path:
    """Where the model is: ``path``, else $FAPCODEC_MODEL_DIR, else the packaged model
    (inside an installed wheel, or ``models/`` of the checkout)."""
    if path is not None:
        return Path(path)
    if os.environ.get(MODEL_ENV):
        return Path(os.environ[MODEL_ENV])
    try:  # installed (wheel or editable): models/ ships as the package fapcodec._models
        return Path(str(importlib.resources.files("fapcodec._models") / DEFAULT_MODEL))
    except ModuleNotFoundError:  # a bare checkout on sys.path
        return Path(__file__).resolve().parents[2] / "models" / DEFAULT_MODEL


def load_model(path: Path | str | None = None) -> HeadModel:
    """Load and validate a head model directory (cached per resolved directory)."""
    return _load(model_directory(path).resolve())


@functools.lru_cache(maxsize=4)
def _load(directory: Path) -> HeadModel:
    document_path = directory / "head.json"
    if not document_path.is_file():
        raise ModelError(f"no head model at {directory} (expected {document_path.name})")
    raw = document_path.read_bytes()
    try:
        doc = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelError(f"{document_path}: not valid JSON ({exc})") from None
    check = _Checker(document_path)
    check.require(isinstance(doc, dict), "the document must be a JSON object")
    check.require(doc.get("format") == MODEL_FORMAT, f"'format' must be '{MODEL_FORMAT}'")
    check.require(
        doc.get("version") == MODEL_VERSION,
        f"version {doc.get('version')!r} is not supported (this fapcodec reads {MODEL_VERSION})",
    )
    check.require(doc.get("units") == "mm", "'units' must be 'mm'")
    check.require(doc.get("index_base") == 0, "'index_base' must be 0")
    subdivision = doc.get("subdivision", {})
    check.require(
        subdivision.get("scheme") == "loop-limit", "subdivision scheme must be loop-limit"
    )
    levels = subdivision.get("levels")
    check.require(isinstance(levels, int) and 0 <= levels <= 4, "subdivision levels must be 0-4")

    points = check.array(doc.get("control_points"), "control_points", (None, 3), float)
    n = len(points)
    check.require(0 < n <= MAX_CONTROL_POINTS, f"control_points: {n} points is not a sane count")
    uv = check.array(doc.get("texture_coordinates"), "texture_coordinates", (n, 2), float)
    check.require(bool(np.all((uv >= 0) & (uv <= 1))), "texture_coordinates must lie in [0, 1]")

    objects = doc.get("objects")
    check.require(isinstance(objects, list) and objects, "'objects' must be a non-empty list")
    names, tris, owner = [], [], []
    for k, obj in enumerate(objects):
        check.require(isinstance(obj, dict) and isinstance(obj.get("name"), str), f"objects[{k}]")
        t = check.array(obj.get("triangles"), f"objects[{k}].triangles", (None, 3), int)
        check.require(bool(np.all((t >= 0) & (t < n))), f"objects[{k}] indexes past the points")
        names.append(obj["name"])
        tris.append(t)
        owner.append(np.full(len(t), k))
    triangles = np.concatenate(tris)
    try:
        MeshTopology.of(triangles)
    except ValueError as exc:
        raise ModelError(f"{document_path}: control mesh is not a manifold: {exc}") from None

    features = doc.get("feature_points")
    check.require(isinstance(features, dict), "'feature_points' must be an object")
    for name, index in features.items():
        check.require(
            isinstance(index, int) and 0 <= index < n, f"feature point {name}: bad index {index}"
        )
    missing = [p for p in REQUIRED_FEATURE_POINTS if p not in features]
    check.require(not missing, f"feature points {missing} are missing")

    tables = {}
    for k, entry in enumerate(doc.get("faps", [])):
        table = _fap_table(check, entry, k, n)
        check.require(table.fap not in tables, f"FAP {table.fap} is defined twice")
        tables[table.fap] = table
    missing_head = [f for f in HEAD_ROTATION_FAPS if f not in tables]
    check.require(not missing_head, f"head rotation FAPs {missing_head} are missing")

    texture_info = doc.get("texture", {})
    texture_path = directory / str(texture_info.get("file", ""))
    check.require(texture_path.is_file(), f"texture file {texture_path.name!r} not found")
    texture_bytes = texture_path.read_bytes()
    image = cv2.imdecode(np.frombuffer(texture_bytes, np.uint8), cv2.IMREAD_COLOR)
    check.require(image is not None, f"{texture_path.name} is not a readable image")
    check.require(
        image.shape[:2] == (texture_info.get("height"), texture_info.get("width")),
        f"{texture_path.name} is {image.shape[1]}x{image.shape[0]}, the document says "
        f"{texture_info.get('width')}x{texture_info.get('height')}",
    )
    digest = hashlib.sha256(raw)
    digest.update(texture_bytes)
    model = HeadModel(
        name=str(doc.get("name", directory.name)),
        directory=directory,
        fingerprint=digest.hexdigest(),
        control_points=points,
        texture_coordinates=uv,
        triangles=triangles,
        triangle_object=np.concatenate(owner),
        object_names=tuple(names),
        feature_points=dict(features),
        fap_tables=tables,
        texture=cv2.cvtColor(image, cv2.COLOR_BGR2RGB),
        subdivision_levels=levels,
    )
    fapus = model.fapus
    bad = [name for name, value in fapus.items() if not value > 0]
    check.require(not bad, f"FAPUs {bad} are not positive: feature points are misplaced")
    return model


def _fap_table(check: _Checker, entry, k: int, n: int) -> FapTable:
    check.require(isinstance(entry, dict), f"faps[{k}] must be an object")
    fap = entry.get("fap")
    check.require(fap in FAPS, f"faps[{k}]: unknown FAP number {fap!r}")
    where = f"FAP {fap}"
    moves = check.array(entry.get("translations", []), f"{where} translations", (None, 4), float)
    indices = moves[:, 0].astype(int)
    check.require(bool(np.all((indices >= 0) & (indices < n))), f"{where}: bad point index")
    rotations = []
    for r in entry.get("rotations", []):
        check.require(isinstance(r, dict), f"{where}: each rotation must be an object")
        pivot = check.array(r.get("pivot"), f"{where} pivot", (3,), float)
        axis = check.array(r.get("axis"), f"{where} axis", (3,), float)
        check.require(abs(np.linalg.norm(axis) - 1) < 1e-4, f"{where}: axis is not a unit vector")
        pts = check.array(r.get("points"), f"{where} rotation points", (None, 2), float)
        idx = pts[:, 0].astype(int)
        check.require(bool(np.all((idx >= 0) & (idx < n))), f"{where}: bad point index")
        rotations.append(Rotation(pivot, axis / np.linalg.norm(axis), idx, pts[:, 1]))
    check.require(len(moves) > 0 or rotations, f"{where} moves nothing")
    return FapTable(fap, indices, moves[:, 1:], tuple(rotations))


class _Checker:
    """Turns every schema violation into a one-line ModelError naming the file."""

    def __init__(self, path: Path):
        self.path = path

    def require(self, condition, message: str) -> None:
        if not condition:
            raise ModelError(f"{self.path}: {message}")

    def array(self, value, what: str, shape: tuple, dtype) -> np.ndarray:
        try:
            a = np.array(value, dtype=dtype)
        except (TypeError, ValueError):
            raise ModelError(f"{self.path}: {what} is not a numeric array") from None
        if a.size == 0 and shape[0] is None:
            a = a.reshape(0, *shape[1:])
        ok = a.ndim == len(shape) and all(
            s is None or s == d for s, d in zip(shape, a.shape, strict=False)
        )
        self.require(ok, f"{what} has shape {a.shape}, expected {shape}")
        self.require(bool(np.all(np.isfinite(a))), f"{what} holds non-finite numbers")
        return a
