"""How far the landmarks' motion strays from the motion of the points they mark:
``python -m benchmarks.landmark_spread``.

The generic head is rendered through the talking script at CIF; frame 0's landmarks are
tied to the model's feature vertices at the truth (as the first-frame fit ties them on
real video), and every later frame's landmark targets (fapcodec.analysis.landmark_rows)
are compared with where the truth puts those vertices. The rms of the difference, as a
part of the distance between the eyes' outer corners, is LANDMARK_SPREAD's measurement;
it is printed per group of points, and the time a frame's landmarks take.
"""

from __future__ import annotations

import json
import time

import numpy as np

from benchmarks.run import FPS, RESULTS
from fapcodec.analysis.landmark_rows import LANDMARK_SPREAD, LandmarkObserver
from fapcodec.camera import Camera
from fapcodec.model import load_model
from fapcodec.render.renderer import Renderer
from fapcodec.scene import Scene
from fapcodec.synthesis import talking

RESULTS_FILE = "landmark_spread.json"
FRAMES = 100
GROUPS = {
    "jaw and lips": ("2.", "8."),
    "lids": ("3.1", "3.2", "3.3", "3.4"),
    "eye corners": ("3.7", "3.8", "3.11", "3.12"),
    "brows": ("4.",),
    "nose": ("9.",),
}


def measure(frames: int = FRAMES) -> dict:
    model = load_model()
    camera = Camera.for_size(352, 288)
    scene = Scene(model, camera)
    truth = talking(model.layout, frames, float(FPS))
    with Renderer(model, camera) as renderer:
        pictures = [renderer.render_colour(scene.vertices(p)) for p in truth]
    observer = LandmarkObserver(scene, truth[0], pictures[0])
    eye_distance = observer.spread / LANDMARK_SPREAD
    errors, seconds = [], []
    for params, picture in zip(truth[1:], pictures[1:], strict=True):
        start = time.perf_counter()
        targets = observer(picture)
        seconds.append(time.perf_counter() - start)
        if targets is None:
            continue
        where = camera.project(scene.vertices(params)[targets.vertices])
        errors.append(np.hypot(*(targets.pixels - where).T) / np.sqrt(2.0))  # per axis
    errors = np.array(errors)
    groups = {}
    for group, prefixes in GROUPS.items():
        chosen = [k for k, name in enumerate(observer.names) if name.startswith(prefixes)]
        groups[group] = float(np.sqrt(np.mean(errors[:, chosen] ** 2)) / eye_distance)
    return {
        "frames": frames,
        "eye_distance_pixels": eye_distance,
        "found": len(errors),
        "rms_per_axis_of_eye_distance": float(np.sqrt(np.mean(errors**2)) / eye_distance),
        "groups": groups,
        "milliseconds_per_frame": 1000.0 * float(np.median(seconds)),
    }


def main() -> None:
    result = measure()
    print(
        f"landmarks found in {result['found']} of {result['frames'] - 1} frames; eye corners "
        f"{result['eye_distance_pixels']:.0f} px apart; {result['milliseconds_per_frame']:.1f} "
        "ms a frame"
    )
    print(f"rms per axis: {result['rms_per_axis_of_eye_distance']:.4f} of the eye distance")
    for group, value in result["groups"].items():
        print(f"  {group:14} {value:.4f}")
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / RESULTS_FILE).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
