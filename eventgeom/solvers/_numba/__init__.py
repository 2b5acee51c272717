"""The solvers' compiled inner loops (numba), one module per concern: ``linalg``, ``pose``, ``abs_pol``,
``velocity``. :mod:`eventgeom.solvers._kernels` gathers them for the lazy loader."""
