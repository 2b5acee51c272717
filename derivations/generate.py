"""Generate the solver cores in ``eventgeom/solvers/_gen/`` from the problem statements.

Usage::

    python -m derivations.generate            # rewrite the committed files (same as --update)
    python -m derivations.generate --update   # the same, spelled out
    python -m derivations.generate --check    # exit 1 and print a unified diff if a committed file differs
    python -m derivations.generate --out DIR  # write into DIR instead
    python -m derivations.generate --report   # also print template sizes and residual histograms
"""

from __future__ import annotations

import argparse
import difflib
import sys
from pathlib import Path

from .autogen import GeneratorOptions, GeneratorResult, run
from .problems import get_problem

__all__ = ["GENERATED", "DEFAULT_OUTPUT", "UPDATE_COMMAND", "generate", "generate_results", "check", "diff", "main"]

GENERATED: dict[str, GeneratorOptions] = {
    "abs_pol": GeneratorOptions(),
    # already accurate without polish (0.02 % of noise-free instances > 1e-6); keeps it fast
    "abs_pol_minimal": GeneratorOptions(newton_steps=0),
}
"""Problems written by :func:`generate`, with their generator options."""

DEFAULT_OUTPUT = Path(__file__).resolve().parent.parent / "eventgeom" / "solvers" / "_gen"

UPDATE_COMMAND = "python -m derivations.generate --update"
"""The command that rewrites the committed generated files (named in every failed check)."""


def generate_results(names: list[str] | None = None, check_solver: bool = False
                     ) -> dict[str, GeneratorResult]:
    """Run the generator for ``names`` (default: every entry of :data:`GENERATED`)."""
    names = sorted(GENERATED) if names is None else names
    return {n: run(get_problem(n), GENERATED[n], check_solver=check_solver) for n in names}


def generate(output_dir: str | Path = DEFAULT_OUTPUT, names: list[str] | None = None) -> list[Path]:
    """Write ``<name>.py`` for every generated problem into ``output_dir``.

    Returns
    -------
    list of Path
        The files written, sorted.
    """
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, res in generate_results(names).items():
        path = out / f"{name}.py"
        path.write_text(res.code, encoding="utf-8")
        paths.append(path)
    return sorted(paths)


def diff(expected: str, path: Path, max_lines: int = 60) -> str:
    """Unified diff from the file at ``path`` (``""`` if missing) to ``expected``, trimmed to
    ``max_lines`` lines (a last line says how many were left out); ``""`` when they are equal."""
    current = path.read_text(encoding="utf-8") if path.exists() else ""
    lines = list(difflib.unified_diff(current.splitlines(keepends=True), expected.splitlines(keepends=True),
                                      fromfile=f"{path} (committed)", tofile=f"{path} (fresh generation)"))
    if len(lines) > max_lines:
        lines = lines[:max_lines] + [f"... {len(lines) - max_lines} more diff lines\n"]
    return "".join(ln if ln.endswith("\n") else ln + "\n" for ln in lines)


def check(output_dir: str | Path = DEFAULT_OUTPUT, max_lines: int = 60) -> dict[str, str]:
    """Generated files in ``output_dir`` that differ from a fresh generation.

    Returns
    -------
    dict
        ``{path: unified diff (trimmed to max_lines)}``, empty when every file is up to date.
    """
    out = Path(output_dir)
    bad = {}
    for name, res in generate_results().items():
        path = out / f"{name}.py"
        if not path.exists() or path.read_bytes() != res.code.encode("utf-8"):
            bad[str(path)] = diff(res.code, path, max_lines) or f"{path}: differs (line endings or encoding)\n"
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m derivations.generate", description=__doc__.split("\n")[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--check", action="store_true", help="exit 1 and print a diff if a committed file differs")
    mode.add_argument("--update", action="store_true", help="rewrite the generated files (the default)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUTPUT, help="output folder")
    ap.add_argument("--report", action="store_true", help="print template sizes and residual histograms")
    args = ap.parse_args(argv)
    if args.check:
        bad = check(args.out)
        for path, text in bad.items():
            print(f"differs from a fresh generation: {path}", file=sys.stderr)
            print(text, file=sys.stderr)
        if bad:
            print(f"to update the generated files run: {UPDATE_COMMAND}", file=sys.stderr)
            return 1
        print(f"generated files in {args.out} are up to date")
        return 0
    if args.report:
        for res in generate_results(check_solver=True).values():
            print(res.summary)
    for p in generate(args.out):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
