"""MPEG-4 facial animation parameters as an ASCII ``.fap`` file, the format open-source
MPEG-4 face players (Xface, Greta) read and write; and parameter sequences from either a
parameter CSV or a ``.fap`` file.

The file: lines starting with ``#`` are comments (this reader also drops a ``#`` and what
follows it on any line). A header ``<version> <name> <fps> <frames>`` (``2.1 anger 25
108``), then two lines per frame: a mask of 68 fields 0/1, one per FAP 1..68, and a value
line, the frame number (from 0) and then the values of the FAPs whose mask is 1, in FAP
order. Some writers emit a 69th mask field, a trailing 0 that belongs to no FAP; it is
accepted when it is 0. FAP 1 (viseme) takes four values (select1 select2 blend def), FAP 2
(expression) six (select1 intensity1 select2 intensity2 init_face def); every other FAP is
one integer in its unit.

Units. A low-level FAP's value counts its unit: 1 FAPU for distances (the FAPU is a
feature-point distance of the neutral face divided by 1024: MNS, MW, ENS, ES, IRISD) and
1e-5 rad for angles (AU). The head model's FAP tables are scaled with the model's own FAPUs
so that one unit moves the FAP's feature point by one of them (docs/MODEL.md), and a
normalised value ``v`` of the parameter CSV is ``v * range`` units (``fapcodec.params``).
So the file's integer is exactly ``round(v * range)`` for this model, and a file written for
another face drives this one with the same meaning: that is what FAPUs are for. Rounding
to integers costs at most half a unit. Head translation is no FAP (MPEG-4 leaves it to the
scene transform) and is not in the file; read back it is 0.

Masks. A FAP whose mask is 0 holds its value from the previous frame (0 before the first),
as a decoder of MPEG-4 FAP streams holds a FAP not sent in a frame. Xface's loader resets
masked-off FAPs to 0 instead, and its writer masks off zero values: in such a file a FAP
that returns to 0 keeps its last value here. Files this module writes set the mask of every
FAP the model implements in every frame, so they mean the same to both kinds of reader.

fapcodec's head models animate only low-level FAPs: visemes and expressions (FAPs 1, 2),
like the values of any FAP the model does not implement, are parsed and then ignored, with
one :class:`FapFileWarning` per file.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from fapcodec.errors import InputError
from fapcodec.fileio import atomic_output, read_text_file
from fapcodec.params import FAPS, TRANSLATIONS, ParameterLayout, read_parameter_csv

FAP_COUNT = 68
VERSION = "2.1"
TRAILING_MASK_FIELDS = 1  # the 69th field some writers add (always 0)
MAX_FPS = 240  # as the command line's --fps
HIGH_LEVEL_TOKENS = {1: 4, 2: 6}  # viseme, expression: values per FAP on the value line
_INTEGER = re.compile(r"[+-]?\d+")


class FapFileWarning(UserWarning):
    """Something in a .fap file the head model cannot show (the command line prints it)."""


@dataclass(frozen=True)
class FapHeader:
    version: str
    name: str
    fps: Fraction
    frames: int
    line: int  # where the header is in the file (1-based)


@dataclass(frozen=True)
class FapSequence:
    """The content of a .fap file.

    ``values[k, f - 1]`` is low-level FAP ``f`` in frame ``k``, in its unit, holding the
    previous frame's value where ``masks[k, f - 1]`` is off (columns of FAPs 1 and 2 stay
    0). ``high_level[k]`` maps FAP 1 or 2, when its mask is on in frame ``k``, to its values.
    ``lines[k]`` is the line of frame ``k``'s value line in the file it was read from.
    """

    name: str
    fps: Fraction
    values: np.ndarray  # (frames, 68) int64
    masks: np.ndarray  # (frames, 68) bool
    high_level: tuple[dict[int, tuple[int, ...]], ...]
    lines: tuple[int, ...] = ()

    def __len__(self) -> int:
        return len(self.values)


# --- writing -------------------------------------------------------------------------------


def fap_sequence(layout: ParameterLayout, values: np.ndarray, name: str, fps: Fraction):
    """Parameter vectors (normalised FAPs) -> integer FAP values with the implemented FAPs'
    masks on in every frame; the head translation is dropped."""
    check_name(name)
    values = np.atleast_2d(np.asarray(values, dtype=float))
    fap_units = np.rint(layout.to_fap_units(values)[:, len(TRANSLATIONS) :]).astype(np.int64)
    columns = [f - 1 for f in layout.faps]
    file_values = np.zeros((len(values), FAP_COUNT), np.int64)
    file_values[:, columns] = fap_units
    masks = np.zeros((len(values), FAP_COUNT), bool)
    masks[:, columns] = True
    return FapSequence(name, Fraction(fps), file_values, masks, ({},) * len(values))


def check_name(name: str) -> None:
    """The header's name is one token: no white space, no comment sign."""
    if not name or any(c.isspace() for c in name) or "#" in name:
        raise InputError(f"sequence name '{name}' must be one word without spaces or '#'")


def fap_text(sequence: FapSequence) -> str:
    """The .fap file of ``sequence``: header, then a mask line and a value line per frame."""
    lines = [f"{VERSION} {sequence.name} {_format_fps(sequence.fps)} {len(sequence)}"]
    for k in range(len(sequence)):
        mask = sequence.masks[k]
        lines.append(" ".join("1" if on else "0" for on in mask))
        fields = [str(k)]
        for column in np.flatnonzero(mask):
            fap = column + 1
            if fap in HIGH_LEVEL_TOKENS:
                fields.extend(str(v) for v in sequence.high_level[k][fap])
            else:
                fields.append(str(sequence.values[k, column]))
        lines.append(" ".join(fields))
    return "\n".join(lines) + "\n"


def write_fap_file(path: Path | str, sequence: FapSequence) -> None:
    text = fap_text(sequence)
    with atomic_output(path) as tmp:
        tmp.write_text(text)


def _format_fps(fps: Fraction) -> str:
    # ten digits bring 30000/1001 back exactly through the reader's limit_denominator(1001)
    return str(fps.numerator) if fps.denominator == 1 else f"{float(fps):.10g}"


# --- reading -------------------------------------------------------------------------------


def read_fap_file(path: Path | str) -> FapSequence:
    """Parse a .fap file; every problem is an :class:`InputError` naming file and line."""
    path = Path(path)
    return parse_fap_text(_read_text(path), str(path))


def read_fap_header(path: Path | str) -> FapHeader:
    path = Path(path)
    for number, fields in _content_lines(_read_text(path)):
        return _parse_header(fields, number, str(path))
    raise InputError(f"{path}: empty .fap file (expected a header like '2.1 anger 25 108')")


def parse_fap_text(text: str, source: str) -> FapSequence:
    lines = _content_lines(text)
    if not lines:
        raise InputError(f"{source}: empty .fap file (expected a header like '2.1 anger 25 108')")
    header = _parse_header(lines[0][1], lines[0][0], source)
    body = lines[1:]
    values, masks, high_level, value_lines = [], [], [], []
    previous = np.zeros(FAP_COUNT, np.int64)
    for pair in range(0, len(body), 2):
        mask_line, mask_fields = body[pair]
        frame = pair // 2
        if frame >= header.frames:
            raise InputError(
                f"{source}:{mask_line}: more frames than the {header.frames} "
                f"the header (line {header.line}) announces"
            )
        mask = _parse_mask(mask_fields, mask_line, source)
        if pair + 1 == len(body):
            raise InputError(f"{source}:{mask_line}: mask line of frame {frame} has no value line")
        value_line, value_fields = body[pair + 1]
        row, tokens = _parse_values(
            value_fields, mask, previous, frame, value_line, mask_line, source
        )
        values.append(row)
        masks.append(mask)
        high_level.append(tokens)
        value_lines.append(value_line)
        previous = row
    if len(values) != header.frames:
        raise InputError(
            f"{source}: the header (line {header.line}) announces {header.frames} frames, "
            f"the file holds {len(values)}"
        )
    return FapSequence(
        header.name,
        header.fps,
        np.array(values),
        np.array(masks),
        tuple(high_level),
        tuple(value_lines),
    )


def _read_text(path: Path) -> str:
    return read_text_file(path, ".fap file")


def _content_lines(text: str) -> list[tuple[int, list[str]]]:
    """(line number, fields) of every line with content once comments are dropped."""
    lines = []
    for number, line in enumerate(text.splitlines(), start=1):
        fields = line.split("#", 1)[0].split()
        if fields:
            lines.append((number, fields))
    return lines


def _parse_header(fields: list[str], line: int, source: str) -> FapHeader:
    where = f"{source}:{line}"
    if len(fields) != 4:
        raise InputError(
            f"{where}: the header must be '<version> <name> <fps> <frames>' "
            f"(e.g. '2.1 anger 25 108'), not '{' '.join(fields)}'"
        )
    version, name, fps_text, frames_text = fields
    try:
        float(version)
    except ValueError:
        raise InputError(f"{where}: version '{version}' is not a number (e.g. 2.1)") from None
    try:
        fps = Fraction(fps_text).limit_denominator(1001)
    except (ValueError, ZeroDivisionError):
        fps = Fraction(0)
    if not 0 < fps <= MAX_FPS:
        raise InputError(f"{where}: frame rate '{fps_text}' is not a number in (0, {MAX_FPS}]")
    if not frames_text.isdigit() or int(frames_text) == 0:
        raise InputError(f"{where}: frame count '{frames_text}' is not a positive integer")
    return FapHeader(version, name, fps, int(frames_text), line)


def _parse_mask(fields: list[str], line: int, source: str) -> np.ndarray:
    where = f"{source}:{line}"
    if len(fields) not in (FAP_COUNT, FAP_COUNT + TRAILING_MASK_FIELDS):
        raise InputError(
            f"{where}: mask line has {len(fields)} fields; MPEG-4 has FAPs 1..{FAP_COUNT} "
            f"(some writers add a 69th, 0)"
        )
    for position, field in enumerate(fields, start=1):
        if field not in ("0", "1"):
            raise InputError(f"{where}: mask field {position} is '{field}', not 0 or 1")
    if len(fields) > FAP_COUNT and fields[FAP_COUNT] != "0":
        raise InputError(
            f"{where}: mask field 69 is 1, but there is no FAP 69 (a 69th field must be 0)"
        )
    return np.array([f == "1" for f in fields[:FAP_COUNT]])


def _parse_values(fields, mask, previous, frame, line, mask_line, source):
    """The value line of ``frame``: its FAP values (masked-off ones held) and high-level
    tokens."""
    where = f"{source}:{line}"
    expected = sum(HIGH_LEVEL_TOKENS.get(c + 1, 1) for c in np.flatnonzero(mask))
    if len(fields) != 1 + expected:
        raise InputError(
            f"{where}: {len(fields) - 1} values after the frame number, the mask on line "
            f"{mask_line} asks for {expected}"
        )
    for position, field in enumerate(fields, start=1):
        if not _INTEGER.fullmatch(field):
            raise InputError(f"{where}: field {position}, '{field}', is not an integer")
    if int(fields[0]) != frame:
        raise InputError(
            f"{where}: frame number {fields[0]} where {frame} was expected (frames count from 0)"
        )
    row = previous.copy()
    high_level = {}
    numbers = iter(int(f) for f in fields[1:])
    for column in np.flatnonzero(mask):
        fap = column + 1
        if fap in HIGH_LEVEL_TOKENS:
            high_level[fap] = tuple(next(numbers) for _ in range(HIGH_LEVEL_TOKENS[fap]))
        else:
            row[column] = next(numbers)
    return row, high_level


# --- parameter sequences -----------------------------------------------------------------


def parameters_from_fap(sequence: FapSequence, layout: ParameterLayout, source: str):
    """Integer FAP values -> normalised parameter vectors of ``layout`` (translation 0).

    A value beyond the FAP's limit (its range times its reach, ``fapcodec.params``) is an
    :class:`InputError` naming its line, as in the parameter CSV; FAPs the layout lacks are
    ignored with one warning.
    """
    values = layout.zeros(len(sequence))
    low_level = [f for f in layout.faps if f not in HIGH_LEVEL_TOKENS]
    for fap in low_level:
        column, spec = fap - 1, FAPS[fap]
        units = sequence.values[:, column]
        largest = spec.limit * spec.range
        beyond = np.flatnonzero(np.abs(units) > largest)
        if len(beyond):
            k = beyond[0]
            where = f"{source}:{sequence.lines[k]}" if sequence.lines else f"{source}: frame {k}"
            raise InputError(
                f"{where}: FAP {fap} ({spec.name}) = {units[k]} is outside the model's "
                f"limit -{largest:g}..{largest:g} {spec.unit}"
            )
        values[:, layout.fap_index(fap)] = units / spec.range
    # a high-level FAP counts once it is sent; a low-level one once it leaves neutral
    sent = sequence.masks.any(axis=0)
    moved = sequence.values.any(axis=0)
    ignored = [
        fap
        for fap in range(1, FAP_COUNT + 1)
        if (sent[fap - 1] if fap in HIGH_LEVEL_TOKENS else moved[fap - 1] and fap not in low_level)
    ]
    if ignored:
        names = ", ".join(f"{f} ({FAPS[f].name})" for f in ignored)
        warnings.warn(
            FapFileWarning(
                f"{source}: the head model does not implement FAP{'s' * (len(ignored) > 1)} "
                f"{names}: ignored"
            ),
            stacklevel=2,
        )
    return values


def read_parameter_sequence(path: Path | str, layout: ParameterLayout) -> np.ndarray:
    """A (frames, parameters) sequence from an MPEG-4 ``.fap`` file, or else a parameter
    CSV (the format is told by the suffix)."""
    path = Path(path)
    if path.suffix.lower() == ".fap":
        return parameters_from_fap(read_fap_file(path), layout, str(path))
    return read_parameter_csv(path, layout)
