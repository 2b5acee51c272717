"""GENERATED solver cores -- written by ``python -m derivations.generate``; never edit by hand.

Each module ``<name>.py`` is generated from ``derivations/problems/<name>.py`` and exposes
``pack(...) -> data``, ``coefficients(data)``, ``solve(data) -> complex roots (..., N, 3)`` and the
constants ``N_SOLUTIONS``, ``N_DATA``, ``UNKNOWNS``, ``ACTION_MONOMIAL``, ``BASIS``, ``TEMPLATE_SHAPE``.
"""
