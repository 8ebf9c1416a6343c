"""The coding layer: quantiser, canonical Huffman code, bitstream writer and reader, checks.

Pure numpy and bitarray: nothing here imports the head model, the renderer or a video
codec, so parsing a stream never needs GL. docs/FORMAT.md is the normative description of
what is written here.
"""

from fapcodec.coding.accounting import StreamStatistics
from fapcodec.coding.header import StreamHeader
from fapcodec.coding.quantiser import (
    PREDICT_LINEAR,
    PREDICT_PREVIOUS,
    ClosedLoop,
    CodedParameter,
    from_micro,
    parameter_id,
    step_micro,
    to_micro,
)
from fapcodec.coding.segments import Damage
from fapcodec.coding.stream import (
    DecodedStream,
    EncodedStream,
    read_stream,
    read_stream_file,
    write_stream,
)

__all__ = [
    "PREDICT_LINEAR",
    "PREDICT_PREVIOUS",
    "ClosedLoop",
    "CodedParameter",
    "Damage",
    "DecodedStream",
    "EncodedStream",
    "StreamHeader",
    "StreamStatistics",
    "from_micro",
    "parameter_id",
    "read_stream",
    "read_stream_file",
    "step_micro",
    "to_micro",
    "write_stream",
]
