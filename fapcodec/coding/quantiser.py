"""Quantiser steps, integer parameter values, and the closed-loop prediction of each frame.

All coding arithmetic is on integers, so encoder and decoder agree bit for bit on every
platform: a parameter's value is held in micro-units (1e-6 of its CSV unit: of the FAP's
range for FAPs, of a millimetre for translations), a quantised value is ``index * step``
micro-units (FORMAT.md's level), and predictions are integer combinations of earlier
indices.

Closed loop: the encoder quantises the change of each parameter relative to the
decoder's prediction, which is built from the decoder's own reconstructions (the previous
index, or the linear extrapolation of the previous two). Since a prediction always lies on
the step grid, the reconstruction is the input rounded to the grid: the error is at most
half a step in every frame and can never accumulate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fapcodec.params import LIGHT_PARAMETERS, PARAMETER_TABLE, ParameterLayout, ParameterSpec

MICRO = 1_000_000  # micro-units per CSV unit
# Step index e -> step in micro-units: four steps per octave, STEP_BASE[e % 4] << e // 4.
STEP_BASE = (64, 76, 91, 108)
STEP_INDEX_LIMIT = 128  # the index has 7 bits in the header
PREDICT_PREVIOUS, PREDICT_LINEAR = 1, 2  # predictor orders


def step_micro(index: int) -> int:
    return STEP_BASE[index % 4] << (index // 4)


# What a stream numbers: the parameter table's rows (tx, ty, tz = 0, 1, 2; FAP n = n + 2),
# then the light (71, 72; docs/FORMAT.md, version 1.2)
STREAM_PARAMETERS: tuple[ParameterSpec, ...] = PARAMETER_TABLE + LIGHT_PARAMETERS
FIRST_LIGHT_PARAMETER = len(PARAMETER_TABLE)


def limit_micro(spec: ParameterSpec, reaching: bool = True) -> int:
    """The largest magnitude of a parameter in micro-units: its range (mm, grey levels) for
    translations and the light, 1 (the normalised range) for FAPs, times its reach when
    ``reaching`` (a stream of version 1.4 or more; the parameter CSV always)."""
    return round((spec.limit if reaching else spec.limit / spec.reach) * MICRO)


def parameter_id(column: str) -> int:
    """The parameter's number in the stream: its row in STREAM_PARAMETERS."""
    return _IDS[column]


_IDS = {spec.column: k for k, spec in enumerate(STREAM_PARAMETERS)}


def to_micro(values: np.ndarray) -> np.ndarray:
    """Parameter values (CSV units) -> int64 micro-units (the CSV's six decimals, exactly)."""
    return np.rint(np.asarray(values, dtype=float) * MICRO).astype(np.int64)


def from_micro(micro: np.ndarray) -> np.ndarray:
    """Micro-units -> float values whose six-decimal CSV text is exact."""
    return np.asarray(micro, dtype=np.int64) / MICRO


@dataclass(frozen=True)
class CodedParameter:
    """How one parameter is coded: which, its quantiser step, and its predictor."""

    parameter: int  # row in STREAM_PARAMETERS
    step_index: int
    order: int = PREDICT_PREVIOUS
    reaching: bool = True  # limited by its reach (version 1.4 on), not its range

    @property
    def spec(self) -> ParameterSpec:
        return STREAM_PARAMETERS[self.parameter]

    @property
    def step(self) -> int:
        return step_micro(self.step_index)

    @property
    def max_level(self) -> int:
        return limit_micro(self.spec, self.reaching) // self.step


def layout_columns(coded: Sequence[CodedParameter], layout: ParameterLayout) -> list[int]:
    """Each coded parameter's column in ``layout``."""
    return [layout.index(c.spec.column) for c in coded]


class ClosedLoop:
    """The decoder's state over one refresh period, shared by encoder and decoder.

    ``start`` sets absolute indices (the first frame or a refresh packet); each later frame
    is ``prediction + residual``, the prediction using only reconstructions since the last
    start, so a refresh makes the decoder independent of everything before it.
    """

    def __init__(self, steps: np.ndarray, orders: np.ndarray, max_levels: np.ndarray):
        self.steps = np.asarray(steps, dtype=np.int64)
        self.linear = np.asarray(orders) == PREDICT_LINEAR
        self.max_levels = np.asarray(max_levels, dtype=np.int64)
        self.previous: np.ndarray | None = None
        self.before: np.ndarray | None = None

    def start(self, indices: np.ndarray) -> np.ndarray:
        self.previous, self.before = np.asarray(indices, dtype=np.int64), None
        return self.previous

    def prediction(self) -> np.ndarray:
        if self.before is None:
            return self.previous
        return np.where(self.linear, 2 * self.previous - self.before, self.previous)

    def nearest_indices(self, micro: np.ndarray) -> np.ndarray:
        """Absolute quantiser indices nearest to ``micro`` (halves round up), within the
        parameters' limits (max_levels)."""
        rounded = np.floor_divide(
            2 * np.asarray(micro, dtype=np.int64) + self.steps, 2 * self.steps
        )
        return np.clip(rounded, -self.max_levels, self.max_levels)

    def encode(self, micro: np.ndarray) -> np.ndarray:
        """Quantise the change from the decoder's prediction; returns the residuals (steps)
        and advances the state exactly as :meth:`decode` of those residuals would."""
        prediction = self.prediction()
        change = np.asarray(micro, dtype=np.int64) - prediction * self.steps
        residuals = np.floor_divide(2 * change + self.steps, 2 * self.steps)
        indices = np.clip(prediction + residuals, -self.max_levels, self.max_levels)
        self.decode(indices - prediction)
        return indices - prediction

    def decode(self, residuals: np.ndarray) -> np.ndarray | None:
        """Apply one frame's residuals; returns the new indices, or None (state unchanged) if
        they leave a parameter's range, which no encoder writes."""
        indices = self.prediction() + np.asarray(residuals, dtype=np.int64)
        if np.any(np.abs(indices) > self.max_levels):
            return None
        self.previous, self.before = indices, self.previous
        return indices
