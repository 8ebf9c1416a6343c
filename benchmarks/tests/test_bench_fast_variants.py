"""The fast variants' benchmark: each variant encodes as the preset with its changes."""

from __future__ import annotations

import pytest

from benchmarks.fast_variants import VARIANTS, fast_replaced
from fapcodec.analysis.presets import PRESETS, preset_settings
from fapcodec.analysis.settings import AnalysisSettings


def test_a_variant_is_fast_with_its_changes_and_fast_comes_back_after():
    kept = dict(PRESETS["fast"])
    with fast_replaced({"max_levels": 1, "landmark_pose": False}):
        changed = preset_settings(AnalysisSettings(), "fast")
        assert changed.max_levels == 1 and not changed.landmark_pose
        assert changed.max_iterations == kept["max_iterations"]
    assert PRESETS["fast"] == kept
    with pytest.raises(RuntimeError), fast_replaced({"max_levels": 1}):
        raise RuntimeError("an encode that fails")
    assert PRESETS["fast"] == kept


def test_every_variant_changes_fast_and_only_its_settings():
    fields = set(AnalysisSettings.__dataclass_fields__)
    for changes in VARIANTS.values():
        assert changes and set(changes) <= fields
        assert any(
            PRESETS["fast"].get(k, getattr(AnalysisSettings(), k)) != v for k, v in changes.items()
        )
