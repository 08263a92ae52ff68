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

``confirm_threshold`` (confirm a track on its first match with a detection at least this confident) is
off by default. It is the one idea of the cross-validated ablation (``docs/bench/track.md``, "Ablation,
cross-validated") with a held-out gain, +0.24 HOTA and +0.08 IDF1 at 0.95, but that gain is one sequence's
(TUD-Stadtmitte +4.4 HOTA; 4 of 11 sequences lose), and it costs 15 % more ID switches (+64 held out), the
measure where robosight leads its peers on unseen data. Not adopted, as ``new_track_threshold`` 0.8 was not.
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
    confirm_threshold: float | None = None


class BoTSORT(ByteTrack):
    """BoT-SORT multi-object tracker (no appearance model); one instance per video stream. ``update`` has
    the contract of :class:`robosight.track.SORT` (confirmed tracks matched in this frame,
    ``tracker_id``, ``data["input_index"]``; input not modified).

    A detection below ``new_track_threshold`` (0.7) starts no track, but one down to ``low_threshold``
    (0.1) still continues a track it overlaps (ByteTrack's second association):

    >>> from robosight.detect import Detections
    >>> def boxes(x1, confidence):
    ...     return Detections([[x, 10, x + 20, 50] for x in x1], confidence, [0] * len(x1))
    >>> tracker = BoTSORT()
    >>> tracker.update(boxes([0, 100], [0.9, 0.5])).tracker_id.tolist()  # the 0.5 box starts nothing
    [1]
    >>> out = tracker.update(boxes([2, 100], [0.3, 0.9]))  # track 1 goes on at 0.3; the 0.9 box is new
    >>> out.tracker_id.tolist(), out.data["input_index"].tolist()
    ([1, 2], [0, 1])
    """

    config: BoTSORTConfig

    def __init__(self, config: BoTSORTConfig | None = None) -> None:
        super().__init__(config or BoTSORTConfig())
