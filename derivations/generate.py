"""Generate the solver cores in ``eventgeom/solvers/_gen/`` from the problem statements.

Usage::

    python -m derivations.generate            # rewrite the committed files
    python -m derivations.generate --check    # exit 1 if any committed file differs
    python -m derivations.generate --out DIR  # write into DIR instead
    python -m derivations.generate --report   # also print template sizes and residual histograms
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .autogen import GeneratorOptions, GeneratorResult, run
from .problems import get_problem

__all__ = ["GENERATED", "DEFAULT_OUTPUT", "generate", "generate_results", "main"]

GENERATED: dict[str, GeneratorOptions] = {
    "abs_pol": GeneratorOptions(),
    # already accurate without polish (0.02 % of noise-free instances > 1e-6); keeps it fast
    "abs_pol_minimal": GeneratorOptions(newton_steps=0),
}
"""Problems written by :func:`generate`, with their generator options."""

DEFAULT_OUTPUT = Path(__file__).resolve().parent.parent / "eventgeom" / "solvers" / "_gen"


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


def check(output_dir: str | Path = DEFAULT_OUTPUT) -> list[str]:
    """Names of the generated files in ``output_dir`` that differ from a fresh generation."""
    out = Path(output_dir)
    bad = []
    for name, res in generate_results().items():
        path = out / f"{name}.py"
        if not path.exists() or path.read_bytes() != res.code.encode("utf-8"):
            bad.append(str(path))
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m derivations.generate", description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if a committed file differs")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUTPUT, help="output folder")
    ap.add_argument("--report", action="store_true", help="print template sizes and residual histograms")
    args = ap.parse_args(argv)
    if args.check:
        bad = check(args.out)
        for b in bad:
            print(f"differs from a fresh generation: {b}", file=sys.stderr)
        if not bad:
            print(f"generated files in {args.out} are up to date")
        return 1 if bad else 0
    if args.report:
        for res in generate_results(check_solver=True).values():
            print(res.summary)
    for p in generate(args.out):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
