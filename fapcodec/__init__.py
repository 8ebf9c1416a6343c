"""fapcodec: model-based coding of talking heads after Eisert & Girod (1997).

The pipeline a program calls is ``fapcodec.pipeline`` (encoder, decoder). The analysis'
sums run in OpenBLAS, whose thread count changes their order and so the last bits of an
estimate: a program that wants the command line's streams byte for byte sets
``OPENBLAS_NUM_THREADS=1`` before numpy is first imported, as the command line does.
"""
