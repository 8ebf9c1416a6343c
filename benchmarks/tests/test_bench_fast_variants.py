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


def test_one_variant_is_fast_itself_and_every_change_is_a_setting():
    assert [changes for changes, _ in VARIANTS.values()].count({}) == 1
    fields = set(AnalysisSettings.__dataclass_fields__)
    for changes, renders in VARIANTS.values():
        assert set(changes) <= fields and renders > 0
