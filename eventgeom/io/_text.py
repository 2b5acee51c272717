"""Small-text-file helpers shared by the readers, and :class:`FormatError`.

``FormatError`` (a :class:`ValueError`) names the file and the 1-based line of the first offending
line. ``text_lines`` yields the non-blank, non-comment lines of a small file as fields;
``parse_float`` parses one field with the decimal grammar ``FLOAT_RE`` shared by every reader.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FormatError", "FLOAT_RE", "BOM", "LINE_SPLIT_RE", "text_lines", "parse_float"]

#: UTF-8 byte-order mark, ignored at the start of a file.
BOM = b"\xef\xbb\xbf"
#: A finite decimal number (ASCII only), the grammar shared by every reader of this package.
FLOAT_RE = re.compile(rb"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
#: Line endings: LF, CRLF or CR.
LINE_SPLIT_RE = re.compile(rb"\r\n|\r|\n")


class FormatError(ValueError):
    """A text file that does not follow its documented format.

    Attributes
    ----------
    path : pathlib.Path
        The file.
    line : int or None
        1-based line number of the first offending line (``None`` when it is the whole file).
    reason : str
        What is wrong.
    """

    def __init__(self, path: str | Path, line: int | None, reason: str) -> None:
        self.path = Path(path)
        self.line = line
        self.reason = reason
        where = f"{self.path}" if line is None else f"{self.path}, line {line}"
        super().__init__(f"{where}: {reason}")

    def __reduce__(self) -> tuple[Any, ...]:  # picklable across processes (joblib, dask)
        return (type(self), (self.path, self.line, self.reason))



def text_lines(path: Path) -> list[tuple[int, list[bytes]]]:
    """Non-blank, non-comment lines of a small text file as ``(line_number, fields)``.

    Lines end with LF, CRLF or CR; fields are separated by runs of ASCII whitespace; lines
    whose first field starts with ``#`` are comments.
    """
    data = path.read_bytes()
    if data.startswith(BOM):
        data = data[len(BOM):]
    out = []
    for k, raw in enumerate(LINE_SPLIT_RE.split(data), start=1):
        fields = raw.split()
        if fields and not fields[0].startswith(b"#"):
            out.append((k, fields))
    return out


def parse_float(path: Path, line: int, name: str, field: bytes) -> float:
    """One finite decimal number (grammar ``FLOAT_RE``) or :class:`FormatError`."""
    if FLOAT_RE.fullmatch(field) is None:
        raise FormatError(path, line, f"{name} is not a decimal number: {field[:40]!r}")
    v = float(field)
    if not np.isfinite(v):
        raise FormatError(path, line, f"{name} must be finite, found {field[:40]!r}")
    return v

