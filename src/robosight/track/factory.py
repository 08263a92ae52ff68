"""Trackers by name: the one mapping from ``botsort`` / ``bytetrack`` / ``sort`` / ``ocsort`` to a tracker."""

from __future__ import annotations

from typing import Any

from robosight.errors import InputError

#: Tracker names, the default first.
TRACKER_CHOICES = ("botsort", "bytetrack", "sort", "ocsort")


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
