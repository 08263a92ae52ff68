"""Trackers by name: the one mapping from ``botsort`` / ``bytetrack`` / ``sort`` / ``ocsort`` to a tracker."""

from __future__ import annotations

from typing import Any

from robosight.errors import InputError

#: Tracker names, the default first.
TRACKER_CHOICES = ("botsort", "bytetrack", "sort", "ocsort")
#: The trackers that have camera-motion compensation (OC-SORT's observation-centric steps do not).
CMC_TRACKERS = ("botsort", "bytetrack", "sort")


def resolve_cmc(name: str, cmc: bool | None) -> bool:
    """Whether tracker ``name`` runs with camera-motion compensation: ``cmc`` None (the default where
    frames exist) means on for every tracker that has it (:data:`CMC_TRACKERS`). :class:`InputError` for
    an unknown name, or ``cmc=True`` asked of a tracker without it."""
    key = str(name).strip().lower()
    if key not in TRACKER_CHOICES:
        raise InputError(f"tracker must be one of {', '.join(TRACKER_CHOICES)}, got '{name}'")
    if cmc is None:
        return key in CMC_TRACKERS
    if cmc and key not in CMC_TRACKERS:
        raise InputError(f"{key} has no camera-motion compensation: leave out --cmc (cmc: true), or use "
                         f"{', '.join(CMC_TRACKERS)}")
    return bool(cmc)


def make_tracker(name: str, cmc: bool = False) -> Any:
    """A fresh tracker (one per stream) for ``name`` (case-insensitive) with its default config;
    ``cmc``: camera-motion compensation by sparse optical flow. :class:`InputError` for other names."""
    from robosight.track import (
        OCSORT,
        SORT,
        BoTSORT,
        BoTSORTConfig,
        ByteTrack,
        ByteTrackConfig,
        OCSORTConfig,
        SORTConfig,
    )

    kinds = {"botsort": (BoTSORT, BoTSORTConfig), "bytetrack": (ByteTrack, ByteTrackConfig),
             "sort": (SORT, SORTConfig), "ocsort": (OCSORT, OCSORTConfig)}
    key = str(name).strip().lower()
    if key not in kinds:
        raise InputError(f"tracker must be one of {', '.join(TRACKER_CHOICES)}, got '{name}'")
    cls, cfg_cls = kinds[key]
    return cls(cfg_cls(cmc="sparse_flow" if cmc else None))
