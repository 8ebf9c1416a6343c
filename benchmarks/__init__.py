"""``make bench`` and its parts.

fapcodec is imported first: it sets the BLAS thread default (see ``fapcodec/__init__.py``),
which acts only before numpy loads, so the benchmarks measure what the CLI runs.
"""

import fapcodec  # noqa: F401
