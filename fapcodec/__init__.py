"""fapcodec: model-based coding of talking heads after Eisert & Girod (1997)."""

import os

# The analysis' least-squares systems are tall and thin (tens of thousands of pixels by
# about 57 parameters) and alternate with llvmpipe's rendering threads: one BLAS thread is
# faster (measured on 2 cores: 16 ms against 50 ms per normal-equation solve under load,
# where OpenBLAS' spinning threads fight the renderer). Only a default: set the variable
# to override it; it acts when fapcodec is imported before numpy.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
