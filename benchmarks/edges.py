"""Where each FAP shows in the picture, and how much of it eq. (9) sees:
``python -m benchmarks.edges [--fap 12 --fap 59 ...]``.

At the Table 1 pair's second frame (jaw open, lids nearly closed), the smoothed synthetic
luma's change per unit of each FAP, by central differences of real renders (a step of
0.05 of the range: large enough that 8-bit rounding is noise, small enough to be local),
is split by where it lies: on the pixels whose equations eq. (9) gives directly, in the
band along occlusion edges, along the silhouette. On the direct pixels, the part of it
that the FAP's column explains (1 - |change - column|^2 / |change|^2) tells whether the
linearisation is right where it is applied; on the mouth's edges, the same for the
two-layer rows (fapcodec.analysis.system.Layers), with the part of the change that lies
there. The figures docs/ANALYSIS.md quotes for the mouth come from here.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from fapcodec.analysis.estimator import FrameEstimator
from fapcodec.analysis.jacobian import vertex_jacobian
from fapcodec.analysis.synthetic import synthetic_luma
from fapcodec.analysis.system import (
    GRADIENT_SMOOTHING,
    ControlPatches,
    build_system,
    occluded_pixels,
    smoothed,
    usable_pixels,
)
from fapcodec.camera import Camera
from fapcodec.model import load_model
from fapcodec.model.assets import HeadModel
from fapcodec.render.renderer import Renderer
from fapcodec.scene import Scene
from fapcodec.synthesis import TABLE1, table1

STEP = 0.05  # of a FAP's range
DEFAULT_FAPS = (3, 4, 5, 12, 13, 19, 20, 35, 36, 48, 51, 52, 59, 60)


@dataclass(frozen=True)
class Visibility:
    fap: int
    used: float  # parts of the change's energy on the analysis' pixels...
    occlusion_band: float  # ... along occlusion edges (left out)
    silhouette_band: float  # ... along the silhouette (left out)
    explained_on_used: float  # by eq. (9)'s column, on the used pixels
    mouth_edges: float  # part of the change on the pixels of the two-layer rows
    explained_on_mouth_edges: float  # by those rows (nan where the FAP shows none there)


def visibility(
    model: HeadModel, size: tuple[int, int], params: np.ndarray, faps: list[int]
) -> list[Visibility]:
    layout = model.layout
    scene = Scene(model, Camera.for_size(*size))
    renderer = Renderer(model, scene.camera)
    patches = ControlPatches.of_model(model)
    tracker = FrameEstimator(scene)  # which surface is outer, which shows through it

    def luma(p):
        frame = renderer.render(scene.vertices(p))
        return frame, synthetic_luma(frame).astype(np.float32)

    frame, synthetic = luma(params)
    used = usable_pixels(frame, patches)
    occlusion = occluded_pixels(frame, patches) & frame.silhouette
    silhouette = frame.silhouette & ~used & ~occlusion
    active = np.zeros(len(layout), bool)
    for fap in faps:
        active[layout.fap_index(fap)] = True
    order = sorted(faps, key=layout.fap_index)  # the system's columns are in layout order
    _, jacobian = vertex_jacobian(scene, params, active, compact=True)
    args = (frame, synthetic, synthetic, scene.camera, renderer.triangles, patches)
    system = build_system(*args, jacobian, GRADIENT_SMOOTHING)
    layers = tracker.synthetic.layers(renderer, scene.vertices(params))
    layered = build_system(*args, jacobian, GRADIENT_SMOOTHING, layers)
    direct = np.zeros(frame.triangle.shape, bool)
    direct[system.rows, system.cols] = True
    on_edge = ~direct[layered.rows, layered.cols]
    results = []
    for fap in faps:
        step = np.zeros(len(layout))
        step[layout.fap_index(fap)] = STEP
        ahead, behind = (smoothed(luma(params + s * step)[1]) for s in (1.0, -1.0))
        change = (ahead.astype(np.float64) - behind) / (2 * STEP)
        energy = max(float(np.sum(change**2)), 1e-12)
        on_used = change[system.rows, system.cols]
        column = system.A[:, order.index(fap)]
        used_energy = max(float(np.sum(on_used**2)), 1e-12)
        on_edges = change[layered.rows[on_edge], layered.cols[on_edge]]
        edge_column = layered.A[on_edge, order.index(fap)]
        edge_energy = float(np.sum(on_edges**2))
        results.append(
            Visibility(
                fap=fap,
                used=used_energy / energy,
                occlusion_band=float(np.sum(change[occlusion] ** 2)) / energy,
                silhouette_band=float(np.sum(change[silhouette] ** 2)) / energy,
                explained_on_used=1.0 - float(np.sum((on_used - column) ** 2)) / used_energy,
                mouth_edges=edge_energy / energy,
                explained_on_mouth_edges=(
                    1.0 - float(np.sum((on_edges - edge_column) ** 2)) / edge_energy
                    if edge_energy > 1e-3 * energy
                    else float("nan")
                ),
            )
        )
    return results


def print_table(rows: list[Visibility]) -> None:
    print("parts of each FAP's picture change, and how much of it the rows there explain")
    print("FAP  direct  occlusion band  silhouette band  explained  mouth edges  explained")
    for r in rows:
        changed = f" (Table 1: {TABLE1[r.fap]:+.1f})" if r.fap in TABLE1 else ""
        print(
            f"{r.fap:3d} {r.used:7.2f} {r.occlusion_band:15.2f} {r.silhouette_band:16.2f} "
            f"{r.explained_on_used:10.2f} {r.mouth_edges:12.2f} "
            f"{r.explained_on_mouth_edges:10.2f}{changed}".replace("nan", "  -")
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.edges", description=__doc__)
    parser.add_argument("--fap", type=int, action="append", help="FAP number (repeatable)")
    args = parser.parse_args(argv)
    model = load_model()
    params = table1(model.layout)[1]
    print_table(visibility(model, (352, 288), params, args.fap or list(DEFAULT_FAPS)))


if __name__ == "__main__":
    main()
