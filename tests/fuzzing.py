"""Shared hypothesis strategy: a text file garbled by a few random edits."""

from __future__ import annotations

from collections.abc import Sequence

from hypothesis import strategies as st

OPS = ("truncate", "replace", "insert", "delete", "swap", "dup")


@st.composite
def garble(draw: st.DrawFn, data: bytes, alphabet: Sequence[int], ops: Sequence[str] = OPS,
           max_edits: int = 4) -> bytes:
    """Apply up to ``max_edits`` edits (truncate, replace/insert/delete bytes, swap/duplicate lines)."""
    buf = bytearray(data)
    for _ in range(draw(st.integers(0, max_edits))):
        op = draw(st.sampled_from(list(ops)))
        if not buf and op != "insert":
            continue
        i = draw(st.integers(0, max(len(buf) - 1, 0)))
        if op == "truncate":
            del buf[i:]
        elif op == "replace":
            buf[i] = draw(st.sampled_from(list(alphabet)))
        elif op == "insert":
            buf[i:i] = bytes(draw(st.lists(st.sampled_from(list(alphabet)), min_size=1, max_size=3)))
        elif op == "delete":
            del buf[i:i + draw(st.integers(1, 4))]
        else:
            lines = bytes(buf).split(b"\n")
            a = draw(st.integers(0, len(lines) - 1))
            b = draw(st.integers(0, len(lines) - 1))
            if op == "swap":
                lines[a], lines[b] = lines[b], lines[a]
            else:
                lines.insert(a, lines[b])
            buf = bytearray(b"\n".join(lines))
    return bytes(buf)
