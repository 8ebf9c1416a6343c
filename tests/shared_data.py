"""The development data in ../shared (never copied into the repository)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

CLIPS = Path(__file__).resolve().parents[1].parent / "shared" / "clips"


def require_clips() -> Path:
    """The clips' directory; skips the test when it is absent, except under CI=true."""
    if not CLIPS.is_dir():
        if os.environ.get("CI") == "true":
            pytest.fail(f"{CLIPS} is required under CI")
        pytest.skip(f"{CLIPS} is absent")
    return CLIPS
