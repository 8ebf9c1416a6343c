"""Wall time of the analysis, accumulated per stage (pyramid, model, render, system, solve)
for ``make bench``."""

from __future__ import annotations

import contextlib
import time
from collections import defaultdict


class StageTimer:
    """Seconds spent in each stage since the last :meth:`clear`, in ``seconds``."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    @contextlib.contextmanager
    def __call__(self, stage: str):
        """Adds the wall time of the ``with`` block to ``stage``."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[stage] += time.perf_counter() - start

    def clear(self) -> None:
        self.seconds.clear()
