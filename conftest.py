"""What the product's tests (tests/) and the benchmarks' tests (benchmarks/tests/) share:
the head model, the scene, the GL context and a renderer, and the ``gl`` marker, which
every test that uses the GL context carries (``pytest -m "not gl"`` runs the rest)."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

from fapcodec.camera import Camera
from fapcodec.errors import RenderError
from fapcodec.landmarks import missing_models, models_directory
from fapcodec.model import load_model
from fapcodec.scene import Scene

CIF = (352, 288)

# property tests check values, never time: a busy machine must not fail them
settings.register_profile("fapcodec", deadline=None)
settings.load_profile("fapcodec")


def pytest_collection_modifyitems(items):
    for item in items:
        if "gl" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.gl)


@pytest.fixture(scope="session")
def model():
    return load_model()


@pytest.fixture(scope="session")
def scene(model):
    return Scene(model, Camera.for_size(*CIF))


@pytest.fixture(scope="session")
def gl():
    """The process's headless GL context; under CI=true a missing context is a failure."""
    from fapcodec.render.context import gl_context

    try:
        return gl_context()
    except RenderError as exc:
        if os.environ.get("CI") == "true":
            pytest.fail(f"GL is required under CI: {exc}")
        pytest.skip(str(exc))


@pytest.fixture
def gl_checked(gl):
    """The GL context, with a check that the test left no GL error behind."""
    yield gl
    assert gl.error == "GL_NO_ERROR"


@pytest.fixture(scope="session")
def renderer(gl, model, scene):
    from fapcodec.render.renderer import Renderer

    return Renderer(model, scene.camera)


@pytest.fixture(scope="session")
def rendered_vertex_object(model):
    """Object index of every rendered vertex (the last object using it; -1 if none does)."""
    triangles = model.basis.triangles
    owner = np.full(len(model.neutral_vertices), -1)
    for k in range(len(model.object_names)):
        owner[np.unique(triangles[model.rendered_object == k])] = k
    return owner


@pytest.fixture(scope="session")
def landmark_models():
    """The face-mesh networks' directory; under CI=true missing files are a failure (make
    setup fetches them)."""
    missing = missing_models()
    if missing:
        message = f"{', '.join(m.name for m in missing)} not in {models_directory()}"
        if os.environ.get("CI") == "true":
            pytest.fail(f"landmark models are required under CI: {message}")
        pytest.skip(message)
    return models_directory()
