"""The real recording: its wall map and an event renderer along its real trajectory.

* :mod:`eventgeom.realdata.wallmap` — a 3D line map of the planar wall of ``ecd_shapes_rotation``
  built from its frames and ground truth (``python -m eventgeom realdata map``).
* :mod:`eventgeom.realdata.render` — *rendered events along the real trajectory* (never real
  events) from a texture of that wall (``python -m eventgeom realdata render``).

Importing this package imports nothing else; import the sub-packages explicitly.
"""
