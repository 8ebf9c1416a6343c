"""``python -m benchmarks.bound``: the Cramer-Rao bound of the Table 1 pair."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.bound import bound_figures, bounds, print_table


@pytest.mark.slow
def test_bound_is_tight_where_the_picture_moves_and_loose_along_the_line_of_sight(
    gl, model, capsys
):
    rows = {r.column: r for r in bounds(model, (176, 144))}
    assert len(rows) == len(model.layout)
    finite = [r.std for r in rows.values() if np.isfinite(r.std)]
    assert all(s > 0 for s in finite)
    # the jaw swings the chin across the picture; pushing the upper lip forward moves it
    # mostly along the line of sight, which the picture barely shows
    assert rows["fap3"].changed and not rows["fap17"].changed
    assert rows["fap17"].std > 5 * rows["fap3"].std
    figures = bound_figures(list(rows.values()))
    assert 0 < figures["changed_mean_std_percent"] < figures["unchanged_max_std_percent"]
    print_table(list(rows.values()))
    table = capsys.readouterr().out
    assert "fap17" in table and "(changed)" in table
