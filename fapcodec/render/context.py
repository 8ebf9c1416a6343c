"""The one place a GL context is created (headless EGL, Mesa's llvmpipe on a CPU)."""

from __future__ import annotations

import functools

from fapcodec.errors import RenderError

INSTALL_HINT = "install EGL and Mesa (on Debian: apt install libegl1 libgl1-mesa-dri)"


@functools.lru_cache(maxsize=1)
def gl_context():
    """A standalone OpenGL 3.3 context, created once per process."""
    try:  # here, not at the top: a missing moderngl is a RenderError, not a traceback
        import moderngl
    except ImportError as exc:
        raise RenderError(f"moderngl is not importable ({exc}); reinstall fapcodec") from None
    try:
        return moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:  # moderngl/glcontext raise bare Exceptions for a missing EGL
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RenderError(f"no headless OpenGL ({reason}): {INSTALL_HINT}") from None
