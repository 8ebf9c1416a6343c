"""The --verbose output of the analysis, shared by analyze and encode."""

from __future__ import annotations

from collections.abc import Sequence

import click
import numpy as np

from fapcodec.analysis.estimator import FrameReport

from .common import frames_phrase


def echo_analysis_statistics(reports: Sequence[FrameReport]) -> None:
    """On stderr, per frame: the Gauss-Newton steps on each pyramid level (coarsest first)
    and the rms temporal difference left on the finest; then the means over the estimated
    frames (``FrameReport.estimated``)."""
    for k, report in enumerate(reports):
        if not report.estimated:
            click.echo(f"frame {k}: the intra picture, fitted, not estimated", err=True)
            continue
        click.echo(
            f"frame {k}: iterations per level {' '.join(map(str, report.iterations))}, "
            f"residual {report.residual:.2f}, light gain {report.gain:.3f} offset "
            f"{report.offset:+.1f}"
            + (", the face found again" if report.reacquired else "")
            + (f", held: {report.gave_up}" if report.gave_up else ""),
            err=True,
        )
    estimated = [report for report in reports if report.estimated]
    if estimated:
        per_level = np.mean([r.iterations for r in estimated], axis=0)
        residuals = [r.residual for r in estimated]
        click.echo(
            f"mean iterations per level (coarsest first) "
            f"{' '.join(f'{n:.1f}' for n in per_level)}, residual mean {np.mean(residuals):.2f} "
            f"max {np.max(residuals):.2f}",
            err=True,
        )


def tracking_note(reports: Sequence[FrameReport]) -> str:
    """'' when every frame was tracked from the previous one and trusted; else how many
    frames were held and why, and in how many the face detector found the face again."""
    held = [k for k, report in enumerate(reports) if report.gave_up]
    found = [k for k, report in enumerate(reports) if report.reacquired]
    note = ""
    if held:
        first = reports[held[0]].gave_up
        note += f"; held {frames_phrase(len(held))} (first: frame {held[0]}, {first})"
    if found:
        note += f"; found the face again in {frames_phrase(len(found))} (first: frame {found[0]})"
    return note
