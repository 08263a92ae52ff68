"""Tracklet linking (:func:`robosight.track.offline.link_tracklets`) in the offline mode, its parameters
chosen by leave-one-sequence-out cross-validation on MOT15-train.

The tracker is the default BoT-SORT (the shipped configuration, the same for every fold); its tracks go
through each candidate offline pipeline: GSI alone (no linking, the offline mode before linking), or
linking with ``max_gap`` G, ``max_distance`` D and ``distinct`` R first (:data:`LINK_GRID`), then GSI. For each held-out
sequence the pipeline with the best HOTA combined over the other ten is chosen and scored on it; the row
combines the eleven held-out results (TrackEval's sums of counts). The synthetic scenes of
:mod:`robosight.bench.track_cv` (exact truth) count the ID switches each candidate leaves.

Run with ``python -m robosight.bench.track_link --cache-dir DIR --workers 2`` (or ``robosight bench
track-cv --link``).
"""

from __future__ import annotations

import argparse
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robosight.bench.track_cv import ScoreCache, cache_key, score_missing, synthetic_scenes

LINK_GRID: dict[str, tuple[Any, ...]] = {"max_gap": (40, 80), "max_distance": (0.25, 0.5, 1.0), "distinct": (None, 0.5, 0.8)}
"""The candidate :func:`~robosight.track.offline.link_tracklets` settings (18, plus no linking)."""

INTERPOLATION = "gsi"
"""The offline mode after linking (interpolation of holes up to 20 frames, then GSI smoothing)."""


def candidate_modes(grid: Mapping[str, Sequence[Any]] = LINK_GRID) -> list[str]:
    """The offline mode names of the candidates: no linking first, then every grid setting."""
    return [INTERPOLATION] + [f"link{g}x{d}{'' if r is None else f'x{r}'}+{INTERPOLATION}"
                              for g in grid["max_gap"] for d in grid["max_distance"] for r in grid["distinct"]]


@dataclass
class LinkCVResult:
    modes: list[str]
    sequences: list[str]
    in_sample: dict[str, dict[str, float]]
    """Each candidate over all sequences (in-sample)."""
    chosen: dict[str, str]
    """Each held-out sequence's choice."""
    held_out: dict[str, float]
    online: dict[str, float]
    """The default tracker online, over all sequences."""
    synthetic: list[dict[str, Any]] = field(default_factory=list)
    scored: int = 0


def run_link_cv(
    data_dir: str | Path | None = None,
    grid: Mapping[str, Sequence[Any]] = LINK_GRID,
    workers: int = 2,
    cache_dir: str | Path | None = None,
    max_gap: int = 20,
    synthetic: bool = True,
) -> LinkCVResult:
    """The cross-validation of the module docstring (``max_gap``: the interpolation's, as in
    :func:`~robosight.bench.track_cv.run_track_cv`)."""
    from robosight.bench.track import MOT15_DIR
    from robosight.bench.track_cv import mot_sequences
    from robosight.track.trackeval_run import combine_scores

    root = str(data_dir if data_dir is not None else MOT15_DIR)
    modes = candidate_modes(grid)
    cache = ScoreCache(cache_dir)
    jobs: list[tuple[Mapping[str, Any], str | None]] = [({}, None)] + [({}, m) for m in modes]
    scored = score_missing(cache, root, jobs, max_gap, workers)
    counts = {m: cache[cache_key({}, m, max_gap)]["counts"] for m in modes}
    names = [s.name for s in mot_sequences(root)[0]]
    chosen: dict[str, str] = {}
    held: dict[str, Any] = {}
    for name in names:
        train = [n for n in names if n != name]
        best = max(range(len(modes)), key=lambda i: (combine_scores({n: counts[modes[i]][n] for n in train})["HOTA"], -i))
        chosen[name] = modes[best]
        held[name] = counts[modes[best]][name]
    res = LinkCVResult(modes, names, {m: combine_scores(counts[m]) for m in modes}, chosen, combine_scores(held),
                       combine_scores(cache[cache_key({}, None, max_gap)]["counts"]), scored=scored)
    if synthetic:
        res.synthetic = synthetic_link_check(modes)
    return res


def synthetic_link_check(modes: Sequence[str]) -> list[dict[str, Any]]:
    """ID switches against the truth and distinct ids on each synthetic scene, the default tracker's
    tracks linked by each mode's setting (no linking for a mode without one)."""
    from robosight.bench.track import id_switches
    from robosight.bench.track_cv import make_config, offline_steps
    from robosight.track import BoTSORT
    from robosight.track.offline import link_tracklets

    rows: list[dict[str, Any]] = []
    for scene, (frames, images) in synthetic_scenes().items():
        tracker = BoTSORT(make_config({"cmc": "sparse_flow"} if images is not None else {}))
        outs = [tracker.update(d, None if images is None else images[i]) for i, d in enumerate(frames)]
        for m in modes:
            link, _ = offline_steps(m)
            linked = link_tracklets(outs, **link) if link is not None else outs
            ids = np.concatenate([d.tracker_id for d in linked if len(d)])
            rows.append({"scene": scene, "mode": m, "idsw": id_switches([(d.data["truth_id"], d.tracker_id) for d in linked]),
                         "ids": int(np.unique(ids).size)})
    return rows


def format_link_report(res: LinkCVResult) -> str:
    """Markdown: each candidate in-sample, the cross-validated choice held out, the folds' choices and the
    synthetic check."""
    cols = ("HOTA", "IDF1", "MOTA", "AssA", "DetA", "IDSW")

    def cells(sc: Mapping[str, float]) -> str:
        return " | ".join(f"{sc[c]:.0f}" if c == "IDSW" else f"{sc[c]:.2f}" for c in cols)

    lines = ["| setting | " + " | ".join(cols) + " | note |", "|---|" + "---|" * (len(cols) + 1)]
    lines.append(f"| default, online | {cells(res.online)} | |")
    for m in res.modes:
        lines.append(f"| default + offline `{m}`, in-sample | {cells(res.in_sample[m])} | |")
    lines.append(f"| **default + offline, linking chosen by cross-validation, held out** | {cells(res.held_out)} | "
                 "each fold's choice |")
    picks = Counter(res.chosen.values())
    lines += ["", "Folds' choices: " + ", ".join(f"`{m}` ×{n}" for m, n in picks.most_common()) + "."]
    if res.synthetic:
        scenes = list(dict.fromkeys(r["scene"] for r in res.synthetic))
        lines += ["", "| mode | " + " | ".join(f"{s}: ID switches (ids)" for s in scenes) + " |",
                  "|---|" + "---|" * len(scenes)]
        for m in res.modes:
            by = {r["scene"]: r for r in res.synthetic if r["mode"] == m}
            lines.append(f"| `{m}` | " + " | ".join(f"{by[s]['idsw']} ({by[s]['ids']})" for s in scenes) + " |")
    lines += ["", f"({res.scored} pipelines scored in this run, the others from the cache.)"]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--data", default=None, help="MOT15-train folder (default ../shared/data/mot/MOT15-train)")
    ap.add_argument("--cache-dir", default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-synthetic", action="store_true")
    a = ap.parse_args(argv)
    print(format_link_report(run_link_cv(a.data, workers=a.workers, cache_dir=a.cache_dir, synthetic=not a.no_synthetic)))


if __name__ == "__main__":
    main()
