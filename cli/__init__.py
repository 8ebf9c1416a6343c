"""The ``fapcodec`` command line (installed as ``fapcodec_cli``)."""

import os

# The analysis' least-squares systems are tall and thin and alternate with llvmpipe's
# rendering threads, which spinning BLAS threads slow down; one thread also fixes the order
# of the sums, so a stream does not depend on the machine's core count. It acts only before
# numpy loads, and this package loads first; the variable, if set, wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
