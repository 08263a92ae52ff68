"""The trackers a tracking bench runs, ours and the peers', behind one small interface (:class:`Runner`):
reset, update on one frame's detections, and the ids out."""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robosight.detect.detections import Detections
from robosight.errors import InputError

OURS = ("sort", "bytetrack", "botsort", "botsort-ideas", "ocsort")
PEERS = ("sv-bytetrack", "trackers-bytetrack", "trackers-sort", "trackers-botsort", "trackers-ocsort")
TRACKER_KEYS = OURS + PEERS
"""Tracker keys for ``only=``."""

LABELS = {
    "sort": "robosight SORT",
    "bytetrack": "robosight ByteTrack",
    "botsort": "robosight BoT-SORT (default)",
    "botsort-ideas": "robosight BoT-SORT, every ablation switch on",
    "ocsort": "robosight OC-SORT",
    "sv-bytetrack": "supervision ByteTrack",
    "trackers-bytetrack": "trackers ByteTrack",
    "trackers-sort": "trackers SORT",
    "trackers-botsort": "trackers BoT-SORT (no CMC)",
    "trackers-ocsort": "trackers OC-SORT",
}
BYTETRACK_PEERS = ("sv-bytetrack", "trackers-bytetrack")

#: ``botsort-ideas``: BoT-SORT with every switch of the cross-validated ablation on (``docs/bench/track.md``;
#: each is off by default), to show what the ideas cost together.
ALL_IDEAS: dict[str, Any] = {
    "buffer_ratio": 0.1, "height_iou": True, "second_stage_lost": True, "confirm_threshold": 0.95,
    "max_age_confidence_power": 4.0, "reupdate": True, "momentum": 0.2, "nsa_kalman": True,
}


# --- adapters ---------------------------------------------------------------------------------------------


class Runner(ABC):
    """One tracker family behind one interface: ``prepare`` converts a scene's frames (outside the timed
    loop), ``make`` builds a fresh tracker, ``step`` is the timed call, ``ids`` reads (truth id, track id)
    pairs and ``to_detections`` our container back from an output."""

    key: str

    def prepare(self, frames: Sequence[Detections], with_truth: bool) -> list[Any]:
        return list(frames) if with_truth else [_strip(d) for d in frames]

    @abstractmethod
    def make(self) -> Any:
        """A fresh tracker."""

    def step(self, tracker: Any, frame: Any) -> Any:
        return tracker.update(frame)

    def pairs(self, out: Any) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(truth ids, tracker ids) of the tracked rows of an output (the input carried ``truth_id``)."""
        return np.asarray(out.data["truth_id"], np.int64), np.asarray(out.tracker_id, np.int64)

    def to_detections(self, out: Any) -> Detections:
        return out  # type: ignore[no-any-return]


def _strip(d: Detections) -> Detections:
    return Detections(xyxy=d.xyxy, confidence=d.confidence, class_id=d.class_id)


class OursRunner(Runner):
    def __init__(self, key: str) -> None:
        from robosight.track import OCSORT, SORT, BoTSORT, BoTSORTConfig, ByteTrack

        self.key = key
        makers: dict[str, Callable[[], Any]] = {
            "sort": SORT, "bytetrack": ByteTrack, "botsort": BoTSORT, "ocsort": OCSORT,
            "botsort-ideas": lambda: BoTSORT(BoTSORTConfig(**ALL_IDEAS)),
        }
        self._make = makers[key]

    def make(self) -> Any:
        return self._make()


class PeerRunner(Runner):
    """supervision / trackers: ``sv.Detections`` in and out; rows with ``tracker_id`` -1 are untracked."""

    def __init__(self, key: str, sv: Any, factory: Callable[[], Any], method: str = "update") -> None:
        self.key = key
        self._sv = sv
        self._factory = factory
        self._method = method

    def prepare(self, frames: Sequence[Detections], with_truth: bool) -> list[Any]:
        out = []
        for d in frames:
            data = {"truth_id": np.asarray(d.data["truth_id"])} if with_truth and "truth_id" in d.data else {}
            out.append(self._sv.Detections(xyxy=d.xyxy.astype(np.float32), confidence=d.confidence,
                                           class_id=d.class_id.astype(int), data=data))
        return out

    def make(self) -> Any:
        return self._factory()

    def step(self, tracker: Any, frame: Any) -> Any:
        return getattr(tracker, self._method)(frame)

    def _tracked(self, out: Any) -> NDArray[np.bool_]:
        tid = out.tracker_id
        if tid is None:
            return np.zeros(len(out), bool)
        return np.asarray(tid) >= 0

    def pairs(self, out: Any) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        keep = self._tracked(out)
        if not keep.any():
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return (np.asarray(out.data["truth_id"], np.int64)[keep], np.asarray(out.tracker_id, np.int64)[keep])

    def to_detections(self, out: Any) -> Detections:
        keep = self._tracked(out)
        n = int(keep.sum())
        if n == 0:
            return Detections(xyxy=np.zeros((0, 4), np.float32), confidence=np.zeros(0, np.float32),
                              class_id=np.zeros(0, np.int32), tracker_id=np.zeros(0, np.int64))
        conf = out.confidence if out.confidence is not None else np.ones(len(out), np.float32)
        return Detections(
            xyxy=np.asarray(out.xyxy, np.float32)[keep],
            confidence=np.asarray(conf, np.float32)[keep],
            class_id=np.zeros(n, np.int32),
            tracker_id=np.asarray(out.tracker_id, np.int64)[keep] + 1,  # MOT ids from 1
        )


def _peer_runners(keys: Sequence[str], notes: list[str]) -> list[Runner]:
    wanted = [k for k in keys if k in PEERS]
    if not wanted:
        return []
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import supervision as sv
    except ImportError:
        notes.append("supervision and trackers not compared: supervision is not installed "
                     "(pip install supervision trackers)")
        return []
    runners: list[Runner] = []
    if "sv-bytetrack" in wanted:
        if hasattr(sv, "ByteTrack"):
            def make_sv() -> Any:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # deprecated since supervision 0.28
                    return sv.ByteTrack()

            runners.append(PeerRunner("sv-bytetrack", sv, make_sv, "update_with_detections"))
        else:
            notes.append(f"supervision {sv.__version__} has no ByteTrack (removed in 0.31; it lives in "
                         "'trackers' now): not compared")
    tkeys = [k for k in wanted if k.startswith("trackers-")]
    if tkeys:
        try:
            import trackers
        except ImportError:
            notes.append("Roboflow trackers not compared: not installed (pip install trackers)")
            return runners
        factories: dict[str, Callable[[], Any]] = {
            "trackers-bytetrack": lambda: trackers.ByteTrackTracker(),
            "trackers-sort": lambda: trackers.SORTTracker(),
            "trackers-botsort": lambda: trackers.BoTSORTTracker(enable_cmc=False),
            "trackers-ocsort": lambda: trackers.OCSORTTracker(),
        }
        for k in tkeys:
            runners.append(PeerRunner(k, sv, factories[k]))
    return runners


def make_runners(only: Sequence[str] | None, notes: list[str]) -> list[Runner]:
    """Runners for the tracker keys in ``only`` (default all, see :data:`TRACKER_KEYS`); peers that are not
    installed are left out with a note. :class:`InputError` for an unknown key."""
    keys = list(only) if only else list(TRACKER_KEYS)
    bad = [k for k in keys if k not in TRACKER_KEYS]
    if bad:
        raise InputError(f"unknown tracker(s) {', '.join(bad)}; choose from: {', '.join(TRACKER_KEYS)}")
    ours: list[Runner] = [OursRunner(k) for k in keys if k in OURS]
    return ours + _peer_runners(keys, notes)
