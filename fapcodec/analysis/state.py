"""The unknowns of one frame's analysis: the parameters and the light, and their order in
the vector the solver steps.

The light is the illumination compensation of the face's luma, ``I_real = (1 + g) I_synth
+ o``: a relative gain ``g`` and an offset ``o`` in grey levels. It carries over from frame
to frame, as lighting does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# gain - 1 and offset: the light of the picture the head shows
FRAME_0_LIGHT = (0.0, 0.0)
LIGHT_UNKNOWNS = 2


@dataclass(frozen=True)
class AnalysisState:
    """An estimate: ``params`` in the scene's parameter layout, ``light`` (gain - 1,
    offset)."""

    params: np.ndarray
    light: np.ndarray | tuple[float, float] = FRAME_0_LIGHT


@dataclass(frozen=True)
class StateLayout:
    """The state vector: the ``parameters`` parameters, then the light's gain - 1 and
    offset. Any per-unknown array (masks, priors, limits) follows the same order."""

    parameters: int

    def __len__(self) -> int:
        return self.parameters + LIGHT_UNKNOWNS

    def join(self, params, light) -> np.ndarray:
        """One vector from a parameter part and a light part."""
        return np.concatenate([np.asarray(params, dtype=float), np.asarray(light, dtype=float)])

    def pack(self, state: AnalysisState) -> np.ndarray:
        return self.join(state.params, state.light)

    def unpack(self, vector: np.ndarray) -> AnalysisState:
        """The state of ``vector``; its parts are views of it."""
        return AnalysisState(self.params(vector), self.light(vector))

    def params(self, vector: np.ndarray) -> np.ndarray:
        """The parameter part of ``vector`` (a view: writing it writes ``vector``)."""
        return vector[: self.parameters]

    def light(self, vector: np.ndarray) -> np.ndarray:
        """The light part of ``vector`` (a view)."""
        return vector[self.parameters :]
