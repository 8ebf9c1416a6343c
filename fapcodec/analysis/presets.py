"""Analysis presets, as x264's: named transforms of the analysis settings that trade
accuracy for speed (``fapcodec encode --preset``).

Each preset is one row of :data:`PRESETS`: the settings it replaces, every other one kept
from the settings the video suits (``fapcodec.pipeline.encoder.AnalysisStart.settings``).
``precise`` replaces nothing: it is the analysis the paper's synthetic figures measure.
The preset does not reach the stream's decoding: a stream names it only in an ancillary
chunk (docs/FORMAT.md, ``encr``).
"""

from __future__ import annotations

import dataclasses

from fapcodec.analysis.settings import AnalysisSettings
from fapcodec.errors import InputError

# docs/ANALYSIS.md, "Presets", gives what each costs and measures (make bench). medium
# keeps the two-layer rows: without them the Table 1 pair's large lip change is not found.
# fast keeps two levels: on the finest alone a real clip's face box fell further below
# precise's than a preset may; it takes the pose from the landmarks, not from a step of
# its own (docs/ANALYSIS.md)
PRESETS: dict[str, dict[str, object]] = {
    "fast": {
        "max_iterations": 1,
        "extra_steps": False,
        "judge_last_step": False,
        "max_levels": 2,
        "layered_edges": False,
        "landmark_pose": True,
    },
    "medium": {"max_iterations": 2, "jacobian_once": True},
    "precise": {},
}
PRESET_NAMES = tuple(PRESETS)
# the frames the encoder's sensitivities are measured at (fapcodec.pipeline.sensitivity),
# where a preset measures fewer than SAMPLE_FRAMES: each costs a render per coded parameter
SENSITIVITY_FRAMES = {"fast": 1}
# the default until another pays for what it costs (docs/ANALYSIS.md, "Presets": medium's
# speed-up is small and it loses Table 1's accuracy)
DEFAULT_PRESET = "precise"


def check_preset(name: str) -> str:
    """``name`` if it is a preset, else a one-line InputError naming the presets."""
    if name not in PRESETS:
        raise InputError(
            f"preset '{name}' is not one of {', '.join(PRESET_NAMES)}", options=("preset",)
        )
    return name


def preset_settings(settings: AnalysisSettings, name: str) -> AnalysisSettings:
    """``settings`` with what preset ``name`` replaces."""
    return dataclasses.replace(settings, **PRESETS[check_preset(name)])
