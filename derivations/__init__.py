"""Symbolic derivations for eventgeom (SymPy): constraints, polynomial problems, and the
elimination-template generator that writes ``eventgeom/solvers/_gen/``.

Nothing in :mod:`eventgeom` imports this package at run time; it only produces code and notebooks.
"""
