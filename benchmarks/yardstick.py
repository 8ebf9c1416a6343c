"""One yardstick for every codec on a real clip: the same reference, the same pixels.

The reference is the clip conformed as ``fapcodec encode`` conforms its input. Every
decoded video (fapcodec's, a classic codec's, the floor's) is measured on it in one pass
over the frames, by luma PSNR:

- in the face box (``fapcodec.facial_area``: the enlarged Haar box of the reference's frame
  0, the same pixels for every codec) and over the full frame, each the mean over frames
  of ``fapcodec.quality.mean_psnr`` (frames identical to the reference left out);
- at the changed pixels: in every frame t >= 1, the pixels whose reference luma differs
  from the reference's frame 0 by more than :data:`CHANGE_THRESHOLD` levels, their squared
  errors pooled over the clip (a per-frame mean would weigh a frame with a few changed
  pixels as much as one where the whole head moved).

The floor is the reference's frame 0 shown for every frame: what a decoder that never
moves the picture scores. A codec's gain over it at the changed pixels is what its
coding of the motion is worth.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from fapcodec.quality import MAX_PSNR_DB, PEAK, identical_count, mean_psnr, psnr

CHANGE_THRESHOLD = 16  # luma levels: above the clips' own coding noise, below a moved edge
FLOOR = "floor"


def pooled_psnr(squared_error: float, pixels: int) -> float:
    """PSNR of the mean squared error ``squared_error / pixels``, capped at MAX_PSNR_DB as
    ``fapcodec.quality.psnr`` is; NaN when there is no pixel."""
    if pixels == 0:
        return float("nan")
    mse = squared_error / pixels
    if mse <= PEAK**2 / 10 ** (MAX_PSNR_DB / 10):
        return MAX_PSNR_DB
    return float(10.0 * math.log10(PEAK**2 / mse))


def changed_pixels(reference: np.ndarray, first: np.ndarray) -> np.ndarray:
    """Boolean mask of the pixels of ``reference`` whose luma differs from ``first`` (the
    reference's frame 0) by more than :data:`CHANGE_THRESHOLD` levels."""
    difference = np.asarray(reference, dtype=np.int16) - np.asarray(first, dtype=np.int16)
    return np.abs(difference) > CHANGE_THRESHOLD


@dataclass
class Tally:
    """One decoded video's per-frame PSNRs and its pooled error at the changed pixels."""

    full: list[float] = field(default_factory=list)
    box: list[float] = field(default_factory=list)
    changed_squared_error: float = 0.0
    changed_count: int = 0

    def figures(self) -> dict:
        return {
            "facial_psnr_db": finite(mean_psnr(self.box)) if self.box else None,
            "psnr_db": finite(mean_psnr(self.full)),
            "identical_frames": identical_count(self.full),
            "changed_psnr_db": finite(pooled_psnr(self.changed_squared_error, self.changed_count)),
        }


class Yardstick:
    """Accumulates the figures of several decoded videos of one reference, frame by frame.

    ``box`` is the face-box mask (None where no face was found: the facial figures are
    then None). The floor is measured alongside every other video."""

    def __init__(self, first: np.ndarray, box: np.ndarray | None) -> None:
        self.first = np.asarray(first)
        self.box = box
        self.frames = 0
        self.changed_count = 0
        self.tallies: dict[str, Tally] = {FLOOR: Tally()}

    def add(self, reference: np.ndarray, decoded: Mapping[str, np.ndarray]) -> None:
        """The next reference frame's luma and each video's decoded luma of it."""
        changed = changed_pixels(reference, self.first) if self.frames else None
        if changed is not None:
            self.changed_count += int(changed.sum())
        reference = np.asarray(reference, dtype=np.float64)
        for name, shown in {FLOOR: self.first, **decoded}.items():
            tally = self.tallies.setdefault(name, Tally())
            tally.full.append(psnr(reference, shown))
            if self.box is not None:
                tally.box.append(psnr(reference, shown, self.box))
            if changed is not None:
                error = reference[changed] - np.asarray(shown, dtype=np.float64)[changed]
                tally.changed_squared_error += float(np.sum(error**2))
                tally.changed_count += int(changed.sum())
        self.frames += 1

    def figures(self) -> dict:
        """Per video: facial (face box), full-frame and changed-pixel PSNR, and each
        one's gain over the floor at the changed pixels; the share of changed pixels."""
        floor = self.tallies[FLOOR].figures()["changed_psnr_db"]
        videos = {}
        for name, tally in self.tallies.items():
            figures = tally.figures()
            changed = figures["changed_psnr_db"]
            figures["changed_gain_over_floor_db"] = (
                None if changed is None or floor is None else changed - floor
            )
            videos[name] = figures
        pixels = self.first.size * max(self.frames - 1, 0)
        return {
            "frames": self.frames,
            "changed_pixel_share": self.changed_count / pixels if pixels else None,
            "videos": videos,
        }


def finite(value: float) -> float | None:
    """``value``, or None for NaN (JSON has no NaN)."""
    return None if value is None or math.isnan(value) else float(value)


def sheet_frames(count: int, shown: int = 5) -> list[int]:
    """``shown`` frame indices spread evenly over ``count`` frames, the first and the last
    among them (fewer when the clip is shorter)."""
    return sorted({round(i) for i in np.linspace(0, count - 1, min(shown, count))})


def measure_videos(
    reference: Iterable[np.ndarray], decoded: Iterable[Mapping[str, np.ndarray]], box
) -> dict:
    """:meth:`Yardstick.figures` of ``decoded`` (per frame: video name -> luma) against
    ``reference`` (lumas), frame 0 of the reference being the floor."""
    stick = None
    for luma, shown in zip(reference, decoded, strict=True):
        if stick is None:
            stick = Yardstick(luma, box)
        stick.add(luma, shown)
    if stick is None:
        raise ValueError("no frames to measure")
    return stick.figures()
