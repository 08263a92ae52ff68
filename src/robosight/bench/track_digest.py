"""SHA-1 digests of every tracker's output rows, for showing that a change to the trackers' code left their
outputs bit-identical: run it before and after, and compare the two listings.

Each line is ``configuration scene digest``: SORT, ByteTrack, BoT-SORT and OC-SORT (with and without its
BYTE stage) at their defaults, each ablation switch of :data:`robosight.bench.track_runners.ALL_IDEAS` alone
and all together on ByteTrack and BoT-SORT, and BoT-SORT with the re-update and momentum together; on
MOT15-train (when present), the 10- and 200-object synthetic scenes and, with camera-motion compensation
from its rendered frames, the panning scene. The digest covers each frame's output boxes, ids and input rows.

``python -m robosight.bench.track_digest [--mot-dir DIR] [--out FILE]`` (about a minute on one core).
"""

from __future__ import annotations

import argparse
import functools
import hashlib
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robosight.detect.detections import Detections


def digest(make: Callable[[], Any], sequences: Sequence[Sequence[Detections]],
           images: Sequence[Any] | None = None) -> str:
    """The digest (16 hex digits) of a fresh tracker from ``make`` over each sequence (``images``: the
    frames of a single sequence, for camera-motion compensation)."""
    h = hashlib.sha1()
    for seq in sequences:
        tracker = make()
        for i, d in enumerate(seq):
            out = tracker.update(d, None if images is None else images[i])
            h.update(out.xyxy.tobytes())
            h.update(np.asarray(out.tracker_id, np.int64).tobytes())
            h.update(np.asarray(out.data["input_index"], np.int64).tobytes())
    return h.hexdigest()[:16]


def configurations() -> dict[str, Callable[..., Any]]:
    """The tracker configurations by name: each a factory taking optional config overrides."""
    from robosight.bench.track_runners import ALL_IDEAS
    from robosight.track import OCSORT, SORT, BoTSORT, BoTSORTConfig, ByteTrack, ByteTrackConfig, OCSORTConfig

    out: dict[str, Callable[..., Any]] = {
        "sort": lambda **kw: SORT(),
        "bytetrack": lambda **kw: ByteTrack(ByteTrackConfig(**kw)),
        "botsort": lambda **kw: BoTSORT(BoTSORTConfig(**kw)),
        "ocsort": lambda **kw: OCSORT(),
        "ocsort_byte": lambda **kw: OCSORT(OCSORTConfig(use_byte=True)),
    }
    for k, v in ALL_IDEAS.items():
        out[f"bot+{k}"] = lambda k=k, v=v, **kw: BoTSORT(BoTSORTConfig(**{k: v, **kw}))
        out[f"byte+{k}"] = lambda k=k, v=v, **kw: ByteTrack(ByteTrackConfig(**{k: v, **kw}))
    out["bot+all"] = lambda **kw: BoTSORT(BoTSORTConfig(**{**ALL_IDEAS, **kw}))
    out["byte+all"] = lambda **kw: ByteTrack(ByteTrackConfig(**{**ALL_IDEAS, **kw}))
    out["bot+reupdate+momentum"] = lambda **kw: BoTSORT(BoTSORTConfig(reupdate=True, momentum=0.2, **kw))
    return out


CMC_CONFIGURATIONS = ("botsort", "bot+all", "bot+reupdate", "bot+momentum")
"""The configurations also run with ``cmc="sparse_flow"`` on the panning scene's frames."""


def track_digests(mot_dir: str | Path | None = None, synthetic: Sequence[int] = (10, 200),
                  panning: bool = True) -> Iterator[tuple[str, str, str]]:
    """``(configuration, scene, digest)`` for every configuration and scene (see the module docstring);
    MOT15 is left out where ``mot_dir`` (default ``../shared/data/mot/MOT15-train``) is not a folder."""
    from robosight.bench.track import MOT15_DIR, panning_scene, synthetic_frames

    scenes: dict[str, list[list[Detections]]] = {}
    root = Path(mot_dir) if mot_dir is not None else MOT15_DIR
    if root.is_dir():
        from robosight.track.mot import list_sequences

        scenes["mot15"] = [s.detections() for s in list_sequences(root)]
    for n in synthetic:
        scenes[f"syn{n}"] = [synthetic_frames(n, 300, 0)[0]]
    configs = configurations()
    for name, make in configs.items():
        for scene, seqs in scenes.items():
            yield name, scene, digest(make, seqs)
    if panning:
        images, dets, _ = panning_scene(150, 0, "pan")
        for name in CMC_CONFIGURATIONS:
            yield name, "pan-cmc", digest(functools.partial(configs[name], cmc="sparse_flow"), [dets], images)


def main(argv: Sequence[str] | None = None) -> None:
    from robosight.files import atomic_write

    ap = argparse.ArgumentParser(prog="python -m robosight.bench.track_digest", description=__doc__.splitlines()[0])
    ap.add_argument("--mot-dir", default=None, help="MOT15-train (default: ../shared/data/mot/MOT15-train)")
    ap.add_argument("--out", default=None, help="write the listing here (atomically; replaces the file)")
    args = ap.parse_args(argv)
    lines = [" ".join(row) for row in track_digests(args.mot_dir)]
    text = "\n".join(lines) + "\n"
    if args.out is None:
        print(text, end="")
    else:
        atomic_write(args.out, text, overwrite=True)


if __name__ == "__main__":
    main()
