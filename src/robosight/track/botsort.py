"""BoT-SORT (Aharon et al. 2022) without appearance features: ByteTrack's two-stage association with
BoT-SORT's Kalman filter over box centre, *width* and height (``"xywh"``, noise scaled by width for x and
w), IoU fused with detection confidence, BoT-SORT's thresholds (first stage 0.6, new tracks 0.7), and
optional camera-motion compensation (``cmc``; needs the frames).

This is robosight's default tracker. Its one departure from BoT-SORT's published settings is
``min_hits=3`` (BoT-SORT confirms on the second match): on MOT15-train with the public detections that
trades a little detection recall for far fewer short false tracks and ID switches (HOTA 38.9 against
38.2, IDF1 51.6 against 50.9 with ``min_hits=2``).

Leave-one-sequence-out cross-validation over 96 settings (:mod:`robosight.bench.track_cv`,
``docs/bench/track.md``) confirms every setting but one: all eleven folds chose ``new_track_threshold`` 0.8
(in-sample HOTA 39.05 against 38.94, held out 38.74). It is not adopted: the gain is within the
per-sequence noise and 0.8 loses recall on every synthetic scene (births wait for very confident
detections, which suits MOT15's detector only).
"""

from __future__ import annotations

from dataclasses import dataclass

from robosight.track.bytetrack import ByteTrack, ByteTrackConfig
from robosight.track.kalman import Parametrization


@dataclass(frozen=True)
class BoTSORTConfig(ByteTrackConfig):
    """:class:`ByteTrackConfig` with BoT-SORT's defaults (see the module docstring); the fields not
    listed here keep ByteTrack's."""

    min_hits: int = 3
    parametrization: Parametrization = "xywh"
    high_threshold: float = 0.6
    new_track_threshold: float = 0.7


class BoTSORT(ByteTrack):
    """BoT-SORT multi-object tracker (no appearance model); one instance per video stream. ``update`` has
    the contract of :class:`robosight.track.SORT` (confirmed tracks matched in this frame,
    ``tracker_id``, ``data["input_index"]``; input not modified)."""

    config: BoTSORTConfig

    def __init__(self, config: BoTSORTConfig | None = None) -> None:
        super().__init__(config or BoTSORTConfig())
