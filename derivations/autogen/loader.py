"""Execute generated solver source as an in-memory module (no dependencies)."""

from __future__ import annotations

import types

__all__ = ["load_module"]


def load_module(code: str, name: str = "generated") -> types.ModuleType:
    """Execute generated source ``code`` as a fresh module named ``name`` (nothing is written to disk)."""
    mod = types.ModuleType(name)
    exec(compile(code, f"<{name}>", "exec"), mod.__dict__)
    return mod
