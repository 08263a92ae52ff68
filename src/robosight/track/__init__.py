"""Multi-object tracking: a batched constant-velocity box Kalman filter, association, the SORT, ByteTrack
BoT-SORT and OC-SORT trackers (per-track state in arrays, one ID counter per tracker instance), offline
post-processing of a recorded tracker output (tracklet linking :func:`link_tracklets`, gap interpolation and
smoothing :func:`interpolate_tracks`, both :func:`offline_postprocess`), MOTChallenge file reading and TrackEval scoring (:mod:`robosight.track.evaluate`, optional ``eval`` extra).

Every tracker's ``update(detections, frame=None)`` returns a new :class:`~robosight.detect.Detections`
of the confirmed tracks matched in that frame, with ``tracker_id`` and ``data["input_index"]``; it never
modifies its input. :class:`BoTSORT` with its defaults is the recommended tracker (``DefaultTracker``).
"""

from robosight.track.botsort import BoTSORT, BoTSORTConfig
from robosight.track.bytetrack import ByteTrack, ByteTrackConfig
from robosight.track.core import CONFIRMED, LOST, TENTATIVE, TrackerConfig
from robosight.track.kalman import BoxKalman
from robosight.track.ocsort import OCSORT, OCSORTConfig
from robosight.track.offline import interpolate_tracks, link_tracklets, offline_postprocess
from robosight.track.sort import SORT, SORTConfig

DefaultTracker = BoTSORT

__all__ = [
    "CONFIRMED",
    "LOST",
    "OCSORT",
    "SORT",
    "TENTATIVE",
    "BoTSORT",
    "BoTSORTConfig",
    "BoxKalman",
    "ByteTrack",
    "ByteTrackConfig",
    "DefaultTracker",
    "OCSORTConfig",
    "SORTConfig",
    "TrackerConfig",
    "interpolate_tracks",
    "link_tracklets",
    "offline_postprocess",
]
