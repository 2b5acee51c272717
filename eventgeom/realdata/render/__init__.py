"""Rendered events along the real trajectory: a planar-wall event renderer.

Everything made here is **rendered events along the real trajectory** (:data:`LABEL`), never real
events: the recording has 0.5 s of real events but 60 s of motion-capture poses and frames, and
the renderer fills the rest with the standard planar model. A texture of the wall is mosaicked
from the frames (:mod:`.texture`), the camera follows the smoothed ground truth with the map's
camera offset, every pixel emits events at log-intensity threshold crossings (:mod:`.model`),
along adaptive render steps (:mod:`.run`); :mod:`.compare` and :mod:`.figures` set the result
beside the real events. Model, calibration and measurements: ``notes/render.md``.

Output: :class:`eventgeom.io.EventArray` (``t`` seconds, ``x``, ``y`` distorted sensor pixels,
``p`` in {0, 1}); through the CLI, the ECD ``events.txt`` plus sidecars.
"""

from .compare import compare_streams, comparison_figure, summary
from .figures import event_frame_figure, sequence_figure, texture_figure
from .model import LABEL, EventRenderer, RenderParams, render_trajectory
from .run import register_cli, render_events, render_to_dir, step_times
from .texture import PlaneTexture, TextureParams, build_texture, cached_texture

__all__ = ["LABEL", "RenderParams", "TextureParams", "PlaneTexture", "EventRenderer", "build_texture",
           "cached_texture", "step_times", "render_trajectory", "render_events", "render_to_dir",
           "compare_streams", "summary", "comparison_figure", "texture_figure", "sequence_figure",
           "event_frame_figure", "register_cli"]
