"""Choosing each parameter's quantiser step and predictor: rate against picture error.

A parameter's quantisation error matters as much as the picture changes with it, and
that varies by four orders of magnitude (a head rotation moves the whole silhouette; a lip
push along the optical axis barely moves a pixel). So steps come from measured image
sensitivities (``sensitivity[i]``: mean squared luma change per frame and per unit of the
parameter squared, see ``fapcodec.pipeline.sensitivity``) by a Lagrangian allocation over
the sequence itself: for every parameter and every candidate step, the rate is the
empirical entropy of its residual symbols plus the Exp-Golomb bits of its absolute
quantiser indices, the distortion is ``sensitivity * squared error`` summed over frames, and one
multiplier, found by bisection, meets the requested distortion at the least total rate.
A parameter whose best choice is never to move is not coded at all.

The two sides of a face are chosen together: a FAP and its mirror (``MIRROR_FAPS``: the
left and right lids, lip corners, brows, ...) get the one step that is best for the two,
so that neither is coded without the other. Chosen apart, a blink whose one lid moves a
few pixels more than the other came out as a wink, the one lid coded and the other
left open; a person's two sides move alike far more often than not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fapcodec.coding.quantiser import (
    MICRO,
    PREDICT_LINEAR,
    PREDICT_PREVIOUS,
    STEP_INDEX_LIMIT,
    ClosedLoop,
    CodedParameter,
    limit_micro,
    parameter_id,
    step_micro,
)
from fapcodec.params import MIRROR_FAPS, ParameterLayout

PEAK = 255.0
_BISECTIONS = 60
_LOG_LAMBDA_RANGE = (-8.0, 16.0)


def target_mse(psnr_db: float) -> float:
    """The mean squared luma error per frame that gives ``psnr_db`` (peak 255)."""
    return PEAK**2 / 10 ** (psnr_db / 10)


def allocate(
    micro: np.ndarray,
    layout: ParameterLayout,
    sensitivity: np.ndarray,
    mse: float,
    refresh_interval: int,
) -> tuple[CodedParameter, ...]:
    """Steps and predictors for ``micro`` ((frames, parameters) in ``layout``, micro-units,
    what the packets will code: ``fapcodec.coding.intra.mapping_offsets``) so that the
    predicted quantisation error stays below ``mse`` per frame at the least rate; returned
    in scan order (most often changing first)."""
    return Candidates(micro, layout, refresh_interval).allocate(sensitivity, mse)


class Candidates:
    """Every parameter's candidate codings of ``micro`` (as ``allocate`` takes it), measured
    once: their rates and errors do not depend on the error allowed, so one encode that
    tries several targets (``EncoderSettings.max_payload_kbit_per_s``) measures them once."""

    def __init__(self, micro: np.ndarray, layout: ParameterLayout, refresh_interval: int):
        micro = np.asarray(micro, dtype=np.int64)
        anchors = np.arange(len(micro)) % refresh_interval == 0
        self.layout, self.frames = layout, len(micro)
        self.options = [_options(micro[:, k], spec, anchors) for k, spec in enumerate(layout.specs)]
        self.groups = _mirror_groups(layout, self.options, np.any(micro != 0, axis=0))

    def allocate(self, sensitivity: np.ndarray, mse: float) -> tuple[CodedParameter, ...]:
        """``allocate``'s choice for ``sensitivity`` and ``mse``."""
        options, groups, layout = self.options, self.groups, self.layout
        distortion = [o.squared_error * g for o, g in zip(options, sensitivity, strict=True)]
        budget = mse * self.frames

        def choose(log_lambda: float) -> tuple[list[int], float]:
            weight = 10**log_lambda
            picks = [0] * len(options)
            for group in groups:
                cost = sum(options[c].rate + weight * distortion[c] for c in group)
                for column in group:
                    picks[column] = int(np.argmin(cost))
            return picks, sum(d[k] for d, k in zip(distortion, picks, strict=True))

        low, high = _LOG_LAMBDA_RANGE
        picks, total = choose(low)
        if total > budget:
            for _ in range(_BISECTIONS):
                middle = (low + high) / 2
                if choose(middle)[1] > budget:
                    low = middle
                else:
                    high = middle
            picks, _ = choose(high)
        chosen = [
            (options[column], k, column)
            for column, k in enumerate(picks)
            if options[column].step_index[k] >= 0
        ]
        chosen.sort(key=lambda item: (-item[0].changes[item[1]], item[2]))
        return tuple(
            CodedParameter(
                parameter_id(layout.columns[column]),
                int(o.step_index[k]),
                PREDICT_LINEAR if o.linear[k] else PREDICT_PREVIOUS,
            )
            for o, k, column in chosen
        )


def _mirror_groups(
    layout: ParameterLayout, options: list, moves: np.ndarray
) -> list[tuple[int, ...]]:
    """The columns chosen together: a FAP with its mirror when the layout has both, both
    move (``moves``, per column; one that never moves is never worth coding) and their
    candidate steps agree; every other column alone."""
    groups, grouped = [], set()
    for column, spec in enumerate(layout.specs):
        if column in grouped:
            continue
        other = MIRROR_FAPS.get(spec.fap) if spec.fap is not None else None
        mirror = layout.columns.index(f"fap{other}") if f"fap{other}" in layout.columns else None
        if (
            mirror is not None
            and moves[column]
            and moves[mirror]
            and np.array_equal(options[column].step_index, options[mirror].step_index)
        ):
            groups.append((column, mirror))
            grouped.add(mirror)
        else:
            groups.append((column,))
    return groups


@dataclass(frozen=True)
class _Options:
    """One parameter's candidate codings: not coded (step index -1), then every step that
    does not exceed the parameter's range."""

    step_index: np.ndarray
    rate: np.ndarray  # bits over the sequence
    squared_error: np.ndarray  # summed over frames, in the parameter's units squared
    linear: np.ndarray  # whether linear extrapolation predicts better than the previous value
    changes: np.ndarray  # frames with a nonzero residual


def _options(micro: np.ndarray, spec, anchors: np.ndarray) -> _Options:
    limit = limit_micro(spec)
    # a step within the range, not just the reach, serves a stream of any version
    narrow = limit_micro(spec, reaching=False)
    step_indices = [i for i in range(STEP_INDEX_LIMIT) if step_micro(i) <= narrow]
    step = np.array([step_micro(i) for i in step_indices], dtype=np.int64)
    x = np.repeat(micro[:, None], len(step), axis=1)
    # Predictions lie on the step grid, so the closed loop reconstructs exactly the input
    # rounded to the grid: the allocation can quantise all frames at once.
    quantised = ClosedLoop(step, np.ones(len(step)), limit // step).nearest_indices(x)
    squared_error = np.sum(((quantised * step - x) / MICRO) ** 2, axis=0)
    residual = {order: _residuals(quantised, anchors, order) for order in (1, 2)}
    bits = {order: _entropy_bits(r) for order, r in residual.items()}
    linear = bits[PREDICT_LINEAR] < bits[PREDICT_PREVIOUS]
    rate = np.where(linear, bits[2], bits[1]) + _signed_exp_golomb_bits(quantised[anchors]).sum(0)
    changes = np.count_nonzero(np.where(linear, residual[2], residual[1]), axis=0)
    return _Options(
        step_index=np.r_[-1, step_indices],
        rate=np.r_[0.0, rate],
        squared_error=np.r_[np.sum((micro / MICRO) ** 2), squared_error],
        linear=np.r_[False, linear],
        changes=np.r_[0, changes],
    )


def _residuals(quantised: np.ndarray, anchors: np.ndarray, order: int) -> np.ndarray:
    """Residuals of the delta frames (rows that are not anchors) under one predictor."""
    previous = np.vstack([quantised[:1], quantised[:-1]])
    prediction = previous
    if order == PREDICT_LINEAR:
        before = np.vstack([quantised[:1], previous[:-1]])
        # linear extrapolation needs two frames since the last anchor
        has_two = ~anchors & ~np.r_[True, anchors[:-1]]
        prediction = np.where(has_two[:, None], 2 * previous - before, previous)
    return (quantised - prediction)[~anchors]


def _entropy_bits(symbols: np.ndarray) -> np.ndarray:
    """Empirical entropy of each column, in bits for the whole column."""
    frames, columns = symbols.shape
    bits = np.zeros(columns)
    if frames == 0:
        return bits
    # every column's runs of equal symbols once sorted, all columns at once: each run
    # is one symbol's count, in the order np.unique gives them
    ordered = np.sort(symbols, axis=0).T
    starts = np.ones(ordered.shape, bool)
    starts[:, 1:] = ordered[:, 1:] != ordered[:, :-1]
    first = np.flatnonzero(starts)
    counts = np.diff(np.r_[first, ordered.size])
    terms = counts * np.log2(counts / frames)
    edges = np.searchsorted(first // frames, np.arange(columns + 1))
    for k in range(columns):
        bits[k] = -np.sum(terms[edges[k] : edges[k + 1]])
    return bits


def _signed_exp_golomb_bits(indices: np.ndarray) -> np.ndarray:
    code = np.where(indices > 0, 2 * indices - 1, -2 * indices)
    return 2 * np.floor(np.log2(code + 1)) + 1
