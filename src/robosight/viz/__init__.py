"""Drawing overlays. Only :mod:`robosight.viz` and the CLI import this package."""

from robosight.viz.draw import annotate_detections, annotate_markers, draw_axes, draw_marker_outlines

__all__ = ["annotate_detections", "annotate_markers", "draw_axes", "draw_marker_outlines"]
