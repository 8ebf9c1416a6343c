"""What one render costs at each analysis level: ``python -m benchmarks.draws``.

The analysis renders the geometry at each pyramid level and the colour at full size every
step; this times those calls alone (the neutral head, 20 renders each, after a warm-up),
so the per-draw figures docs/ANALYSIS.md quotes can be rerun.
"""

from __future__ import annotations

import time

from fapcodec.analysis.pyramid import auto_levels, level_camera
from fapcodec.camera import Camera
from fapcodec.model import load_model
from fapcodec.render.renderer import Renderer
from fapcodec.scene import Scene

REPEATS = 20


def milliseconds(call) -> float:
    call()
    start = time.perf_counter()
    for _ in range(REPEATS):
        call()
    return (time.perf_counter() - start) / REPEATS * 1000.0


def main() -> None:
    model = load_model()
    camera = Camera.for_size(352, 288)
    vertices = Scene(model, camera).vertices(model.layout.zeros())
    print(f"{'level':>5} {'size':>9} {'geometry ms':>11} {'colour ms':>9} {'both ms':>7}")
    for level in range(auto_levels(camera.width, camera.height)):
        c = level_camera(camera, level)
        renderer = Renderer(model, c)
        geometry = milliseconds(lambda r=renderer: r.render(vertices, colour=False))
        colour = milliseconds(lambda r=renderer: r.render_colour(vertices))
        both = milliseconds(lambda r=renderer: r.render(vertices))
        print(f"{level:5d} {c.width:4d}x{c.height:<4d} {geometry:11.1f} {colour:9.1f} {both:7.1f}")


if __name__ == "__main__":
    main()
