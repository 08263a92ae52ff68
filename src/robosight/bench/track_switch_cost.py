"""What each ablation switch costs per frame: BoT-SORT at its defaults, then with each switch of
:data:`robosight.bench.track_runners.ALL_IDEAS` alone, then with all of them, on the same detections in the
same run (wall-clock ``update()`` time, best of ``repeats`` passes over every sequence, so the figures are
the machine's least-loaded pass).

This is the breakdown behind the one speed goal of the tracking issue that is not met (every switch on at
3x the fastest peer on MOT15): it says which switches a compiled frame step would have to cover.

``python -m robosight.bench.track_switch_cost [--mot-dir DIR] [--objects N] [--repeats R]``: MOT15-train
(default ``../shared/data/mot/MOT15-train``) when present, and the synthetic scene with ``N`` objects in
view (default 200; 0 skips it).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robosight.detect.detections import Detections
from robosight.errors import InputError


@dataclass(frozen=True)
class SwitchCost:
    """One scene's figures: ``us_per_frame`` by configuration (``"default"``, each switch name as
    ``name=value``, ``"all"``), over ``frames`` frames."""

    scene: str
    frames: int
    us_per_frame: dict[str, float]


def _configs() -> dict[str, Callable[[], Any]]:
    from robosight.bench.track_runners import ALL_IDEAS
    from robosight.track import BoTSORT, BoTSORTConfig

    def maker(**overrides: Any) -> Callable[[], Any]:
        return lambda: BoTSORT(BoTSORTConfig(**overrides))

    out = {"default": maker()}
    out.update({f"{k}={v}": maker(**{k: v}) for k, v in ALL_IDEAS.items()})
    out["all"] = maker(**ALL_IDEAS)
    return out


def _best_us_per_frame(make: Callable[[], Any], sequences: Sequence[Sequence[Detections]], repeats: int) -> float:
    n = sum(len(s) for s in sequences)
    best = float("inf")
    for _ in range(repeats):
        total = 0.0
        for seq in sequences:
            tracker = make()
            update = tracker.update
            t0 = time.perf_counter()
            for d in seq:
                update(d)
            total += time.perf_counter() - t0
        best = min(best, total)
    return best / n * 1e6


def measure(scene: str, sequences: Sequence[Sequence[Detections]], repeats: int = 5) -> SwitchCost:
    """Every configuration of :func:`_configs` on ``sequences``; the passes of one configuration follow each
    other (each warm), the configurations in a fixed order."""
    if repeats < 1:
        raise InputError(f"repeats must be >= 1, got {repeats}")
    if not sequences or not any(len(s) for s in sequences):
        raise InputError(f"scene {scene!r} has no frames")
    costs = {name: _best_us_per_frame(make, sequences, repeats) for name, make in _configs().items()}
    return SwitchCost(scene, sum(len(s) for s in sequences), costs)


def format_report(results: Sequence[SwitchCost]) -> str:
    """A Markdown table: per configuration, µs per frame and the difference to the default, per scene."""
    names = list(results[0].us_per_frame)
    head = "| configuration | " + " | ".join(f"{r.scene}: µs/frame (Δ default)" for r in results) + " |"
    lines = [head, "|---|" + "---|" * len(results)]
    for name in names:
        cells = []
        for r in results:
            us, base = r.us_per_frame[name], r.us_per_frame["default"]
            cells.append(f"{us:.1f}" if name == "default" else f"{us:.1f} ({us - base:+.1f})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    summed = {r.scene: r.us_per_frame["default"] + sum(v - r.us_per_frame["default"] for k, v in r.us_per_frame.items()
                                                      if k not in ("default", "all")) for r in results}
    lines.append("")
    lines.append("Sum of the switches' single costs on the default: "
                 + ", ".join(f"{s} {v:.1f} µs/frame" for s, v in summed.items())
                 + " (against the measured 'all' row: together the switches can cost more or less than the sum, "
                   "where one turns another's shortcut off or shares its work).")
    lines.append(f"Frames: {', '.join(f'{r.scene} {r.frames}' for r in results)}; wall-clock update() time, best "
                 "pass; compare within one run.")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    from robosight.bench.track import MOT15_DIR, synthetic_frames

    ap = argparse.ArgumentParser(prog="python -m robosight.bench.track_switch_cost", description=__doc__.split("\n\n")[0])
    ap.add_argument("--mot-dir", default=str(MOT15_DIR), help="MOT15-train folder (skipped if absent)")
    ap.add_argument("--objects", type=int, default=200, help="objects in view of the synthetic scene (0: none)")
    ap.add_argument("--repeats", type=int, default=5, help="passes per configuration; the best counts")
    args = ap.parse_args(argv)
    results = []
    if Path(args.mot_dir).is_dir():
        from robosight.bench.track_cv import mot_sequences

        seqs, dets = mot_sequences(args.mot_dir)
        results.append(measure("MOT15-train", [dets[s.name] for s in seqs], args.repeats))
    if args.objects > 0:
        results.append(measure(f"{args.objects} objects", [synthetic_frames(args.objects, 300)[0]], args.repeats))
    if not results:
        raise SystemExit("nothing to measure: no MOT15 folder and --objects 0")
    print(format_report(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
