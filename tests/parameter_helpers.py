"""Parameter vectors the tests build by column name."""

from __future__ import annotations


def params_with(layout, **values):
    """The layout's zero vector with the named columns (``tx``, ``fap3``, ...) set."""
    params = layout.zeros()
    for column, value in values.items():
        params[layout.index(column)] = value
    return params
