"""How precisely the picture itself pins down each parameter:
``python -m benchmarks.bound [--size 352x288] [--step 0.02]``.

The Cramer-Rao bound of the Table 1 pair's second frame: with the picture's luma ``I(p)``
(the antialiased render, before rounding) and the only noise an 8-bit video adds, its
rounding (variance 1/12 level^2 a pixel, independent between pixels), no unbiased estimator
of all parameters together can have a smaller covariance than ``(J^T J / (1/12))^-1``,
where ``J`` = dI/dp over every pixel, here by central differences of real renders. That
sets a floor under the analysis' errors (``make bench``'s Table 1 rows), whatever the
analysis does: a target below it asks for more than the frame holds. Hidden parameters
(the eyeballs under the nearly closed lids) have no bound.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from fapcodec.camera import Camera
from fapcodec.model import load_model
from fapcodec.model.assets import HeadModel
from fapcodec.render.renderer import Renderer
from fapcodec.scene import Scene
from fapcodec.synthesis import TABLE1, table1
from fapcodec.video.colour import rgb_to_luma

ROUNDING_VARIANCE = 1.0 / 12.0  # of a uniform error in [-0.5, 0.5] level
STEP = 0.02  # of a FAP's range, the central differences' default step (--step)
TRANSLATION_STEP_MM = 0.2  # ... for the translations


@dataclass(frozen=True)
class Bound:
    column: str  # "tx" or "fapN"
    changed: bool  # one of the Table 1 pair's changed FAPs
    std: float  # smallest standard deviation: range units (FAPs), mm (translations); inf: hidden


def bounds(model: HeadModel, size: tuple[int, int], step: float = STEP) -> list[Bound]:
    layout = model.layout
    scene = Scene(model, Camera.for_size(*size))
    renderer = Renderer(model, scene.camera)
    params = table1(layout)[1]

    def luma(p):
        return rgb_to_luma(renderer.render(scene.vertices(p)).colour).ravel()

    columns = []
    for i, column in enumerate(layout.columns):
        h = TRANSLATION_STEP_MM if column in ("tx", "ty", "tz") else step
        up, down = params.copy(), params.copy()
        up[i] += h
        down[i] -= h
        columns.append((luma(up) - luma(down)) / (2.0 * h))
    J = np.stack(columns, axis=1).astype(np.float64)
    shown = np.any(J != 0.0, axis=0)
    fisher = J[:, shown].T @ J[:, shown] / ROUNDING_VARIANCE
    std = np.full(len(layout), np.inf)
    std[shown] = np.sqrt(np.diag(np.linalg.inv(fisher)))
    changed = {f"fap{f}" for f in TABLE1}
    return [Bound(c, c in changed, float(s)) for c, s in zip(layout.columns, std, strict=True)]


def bound_figures(rows: list[Bound]) -> dict:
    """The mean bound over the changed FAPs and the largest over the unchanged ones that
    show, in % of range (``make bench``'s Table 1 rows)."""
    faps = [r for r in rows if r.column.startswith("fap") and np.isfinite(r.std)]
    return {
        "changed_mean_std_percent": 100 * float(np.mean([r.std for r in faps if r.changed])),
        "unchanged_max_std_percent": 100 * max(r.std for r in faps if not r.changed),
    }


def print_table(rows: list[Bound]) -> None:
    faps = [r for r in rows if r.column.startswith("fap")]
    changed = [r.std for r in faps if r.changed]
    unchanged = [r for r in faps if not r.changed and np.isfinite(r.std)]
    hidden = [r.column for r in faps if not np.isfinite(r.std)]
    print("Cramer-Rao bound, Table 1 pair's second frame (8-bit rounding the only noise)")
    print(
        f"  changed FAPs: mean std {100 * np.mean(changed):.3f} % of range, "
        f"expected mean |error| {100 * np.sqrt(2 / np.pi) * np.mean(changed):.3f} %"
    )
    print(
        f"  unchanged FAPs: {sum(r.std > 0.001 for r in unchanged)} of {len(unchanged)} "
        f"with std above 0.1 % of range; hidden: {', '.join(hidden) or 'none'}"
    )
    print(f"  {'parameter':>9} {'std':>9}")
    for r in sorted(rows, key=lambda r: -r.std if np.isfinite(r.std) else -np.inf):
        if not np.isfinite(r.std):
            continue
        unit = "mm" if not r.column.startswith("fap") else "%"
        value = r.std if unit == "mm" else 100 * r.std
        mark = "  (changed)" if r.changed else ""
        print(f"  {r.column:>9} {value:8.4f} {unit}{mark}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bound", description=__doc__)
    parser.add_argument("--size", default="352x288", help="picture size WxH [352x288]")
    parser.add_argument("--step", type=float, default=STEP, help=f"FAP step [{STEP}]")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))
    print_table(bounds(load_model(), (width, height), args.step))


if __name__ == "__main__":
    main()
