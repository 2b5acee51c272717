"""Pictures of a generator run: the template's sparsity pattern and a spy plot of it.

Columns are ordered as in the template: excessive | reducible | basis monomials (``C0`` is the
first two groups, ``C1`` the basis). Entry points: :func:`template_pattern`, :func:`spy`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .result import GeneratorResult

__all__ = ["template_pattern", "spy"]


def template_pattern(res: GeneratorResult) -> np.ndarray:
    """Boolean sparsity of ``[C0 | C1]``, shape ``(rows, C0 columns + C1 columns)``, from the fill
    index arrays of a finished run (``run(problem)``).

    Raises
    ------
    ValueError
        If ``res`` has not been through the coefficients stage.
    """
    if res.c0_idx is None or res.c1_idx is None:
        raise ValueError("res: run the generator through the coefficients stage first (c0_idx is None)")
    nr, n0, n1 = res.template_shape
    M = np.zeros((nr, n0 + n1), bool)
    i0, i1 = np.asarray(res.c0_idx), np.asarray(res.c1_idx)
    M[i0 // n0, i0 % n0] = True
    M[i1 // n1, n0 + i1 % n1] = True
    return M


def spy(res: GeneratorResult, ax: Any, title: str) -> np.ndarray:
    """Draw :func:`template_pattern` on the matplotlib axes ``ax``: a red line between ``C0`` and
    ``C1``, blue dashes after the excessive columns; the title gives the sizes and the fill.

    Returns
    -------
    ndarray of bool
        The pattern drawn.
    """
    M = template_pattern(res)
    n0 = res.template_shape[1]
    ax.spy(M, markersize=1.2, color="k")
    ax.axvline(n0 - 0.5, color="r", lw=0.8)
    ax.axvline(len(res.excessive) - 0.5, color="b", lw=0.6, ls="--")
    ax.set_title(f"{title}: C0 {M.shape[0]}x{n0} | C1 {M.shape[0]}x{M.shape[1] - n0}, "
                 f"{M.mean() * 100:.1f}% non-zero", fontsize=9)
    return M
