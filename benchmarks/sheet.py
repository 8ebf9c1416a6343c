"""The contact sheet of a clip: the same frames of the reference and of each decoded video.

One row per video (the reference first), one column per frame, each row under a title
strip and each picture labelled with its frame number; the face box of the yardstick is
outlined in every picture, so what the facial figure measures is in view. Luma only:
the figures are of the luma, and a colour shift would draw the eye away from the shape.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

TITLE = 24  # pixels of the strip above each row
GAP = 4  # pixels between the pictures of a row
BOX_COLOUR = (0, 200, 0)  # BGR
FONT_SCALE = 0.5


def sheet_size(rows: int, columns: int, width: int, height: int) -> tuple[int, int]:
    """(width, height) of a sheet of ``rows`` x ``columns`` pictures of width x height."""
    return columns * width + (columns - 1) * GAP, rows * (TITLE + height)


def contact_sheet(
    rows: Sequence[tuple[str, Sequence[np.ndarray]]],
    frames: Sequence[int],
    box: tuple[int, int, int, int] | None = None,
) -> np.ndarray:
    """The sheet as an HxWx3 uint8 BGR picture: ``rows`` are (title, lumas), one luma per
    frame of ``frames``, all of one size; ``box`` is (x0, y0, x1, y1), half-open."""
    import cv2

    height, width = np.shape(rows[0][1][0])
    sheet_width, sheet_height = sheet_size(len(rows), len(frames), width, height)
    sheet = np.full((sheet_height, sheet_width, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for r, (title, pictures) in enumerate(rows):
        if len(pictures) != len(frames):
            raise ValueError(f"row '{title}' has {len(pictures)} pictures for {len(frames)}")
        top = r * (TITLE + height)
        cv2.putText(sheet, title, (4, top + TITLE - 7), font, FONT_SCALE, (0, 0, 0), 1, cv2.LINE_AA)
        for c, (frame, luma) in enumerate(zip(frames, pictures, strict=True)):
            if np.shape(luma) != (height, width):
                raise ValueError(f"row '{title}': a {np.shape(luma)} picture among {height, width}")
            grey = np.clip(np.rint(luma), 0, 255).astype(np.uint8)
            tile = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
            if box is not None:
                x0, y0, x1, y1 = box
                cv2.rectangle(tile, (x0, y0), (x1 - 1, y1 - 1), BOX_COLOUR, 1)
            label = f"frame {frame}"
            (text_w, text_h), base = cv2.getTextSize(label, font, FONT_SCALE, 1)
            cv2.rectangle(tile, (0, 0), (text_w + 6, text_h + base + 6), (0, 0, 0), -1)
            cv2.putText(
                tile, label, (3, text_h + 3), font, FONT_SCALE, (255, 255, 255), 1, cv2.LINE_AA
            )
            left = c * (width + GAP)
            sheet[top + TITLE : top + TITLE + height, left : left + width] = tile
    return sheet


def write_contact_sheet(
    path: Path,
    rows: Sequence[tuple[str, Sequence[np.ndarray]]],
    frames: Sequence[int],
    box: tuple[int, int, int, int] | None = None,
) -> None:
    """:func:`contact_sheet` written to ``path`` as a PNG."""
    import cv2

    # the sheets are kept in the repository: the smallest lossless file
    if not cv2.imwrite(
        str(path), contact_sheet(rows, frames, box), [cv2.IMWRITE_PNG_COMPRESSION, 9]
    ):
        raise OSError(f"cannot write {path}")
