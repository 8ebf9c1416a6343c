"""``make bench`` and its parts.

The benchmarks run with the command line's BLAS thread count (``fapcodec_cli``), set here
before numpy loads, so they measure what the CLI runs.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
