"""``python -m benchmarks.edges``: where a FAP's image change lies, and what eq. (9) sees."""

from __future__ import annotations

import numpy as np

from benchmarks.edges import print_table, visibility
from fapcodec.synthesis import table1


def test_splits_each_faps_change_and_checks_the_linearisation(gl, model, capsys):
    rows = visibility(model, (176, 144), table1(model.layout)[1], [35, 12])
    for row in rows:
        parts = (row.used, row.occlusion_band, row.silhouette_band)
        assert all(0.0 <= p <= 1.0 for p in parts) and sum(parts) <= 1.0 + 1e-9
    brow, lip_corner = rows
    # a brow moves skin in the open: seen on the used pixels, where eq. (9) matches it
    assert brow.used > 0.9 and brow.explained_on_used > 0.8, brow
    # the inner lip corner shows along the mouth's opening, an occlusion edge, where the
    # two-layer rows take the pixels eq. (9) alone leaves out; a brow shows nothing there
    assert lip_corner.occlusion_band > lip_corner.used, lip_corner
    assert lip_corner.mouth_edges > 0.5 and lip_corner.explained_on_mouth_edges > 0.5
    assert brow.mouth_edges < 0.01 and np.isnan(brow.explained_on_mouth_edges)
    print_table(rows)
    table = capsys.readouterr().out
    assert " 35 " in table and " 12 " in table and "Table 1: +0.6" in table
