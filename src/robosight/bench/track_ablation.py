"""The cross-validated ablation of tracking ideas (``docs/bench/track.md``, "Ablation, cross-validated"):
each idea's parameter chosen per fold on the other MOT15 sequences (:func:`run_ablation_cv`), on top of the
fold's own base choice, scored on the held-out one, beside the baseline of the same run, with the
synthetic-scene check. Run: ``python -m robosight.bench.track_ablation [--ablation NAME]...``."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robosight.bench.track_cv import (
    DEFAULT_GRID,
    ScoreCache,
    TrackCVResult,
    cache_key,
    describe,
    grid_configs,
    make_config,
    run_track_cv,
    score_missing,
    synthetic_check,
)
from robosight.errors import InputError

ABLATION_GRIDS: dict[str, dict[str, tuple[Any, ...]]] = {
    "biou": {"buffer_ratio": (0.1, 0.2, 0.3)},
    "hmiou": {"height_iou": (True,)},
    "second-stage": {"low_threshold": (0.1, 0.55), "second_match_threshold": (0.3, 0.4, 0.5),
                     "second_stage_lost": (False, True)},
    "confident-birth": {"confirm_threshold": (0.9, 0.95, 0.99)},
    "confidence-death": {"max_age_confidence_power": (2.0, 4.0, 8.0)},
    "oru": {"reupdate": (True,)},
    "ocm": {"momentum": (0.1, 0.2, 0.4)},
}
"""Ideas measured one at a time with their own parameter chosen by cross-validation (:func:`run_ablation_cv`),
by name: a grid over :class:`~robosight.track.BoTSORTConfig` switches, every one off by default. ``biou``:
buffered IoU (``buffer_ratio``); ``hmiou``: height-modulated IoU; ``second-stage``: the low-score stage's cut (MOT15's public scores start
at 0.5, so 0.55 halves the band below ``high_threshold``), its least IoU and whether lost tracks take part;
``confident-birth``: confirm a track on a detection at least this confident; ``confidence-death``: a lost
track's ``max_age`` times its mean confidence to this power; ``oru``: OC-SORT's re-update; ``ocm``: OC-SORT's
observation-centric momentum (``momentum``, its ``inertia``) in the first stage."""

ABLATION_REFERENCE: dict[str, Any] = {"confirm_threshold": None}
"""What the ablation measures against: the defaults as they were when its table was made (every switch
off), so :func:`ablation_main` reproduces the table whatever a default becomes. The grid's
configurations, the in-sample rows and the synthetic check all carry these overrides."""


@dataclass
class AblationResult:
    """One idea of :data:`ABLATION_GRIDS` under cross-validation: ``candidates`` (override dicts, the
    idea's grid), per fold the candidate ``chosen`` on the other sequences (on top of the fold's own
    base choice), the ``held_out`` figures of those choices combined, the ``baseline`` (the folds' base
    choices alone, held out) and each candidate on the default, in-sample (``default_in_sample``)."""

    name: str
    candidates: list[dict[str, Any]]
    chosen: dict[str, int]
    held_out: dict[str, float]
    baseline: dict[str, float]
    default_in_sample: list[dict[str, float]]
    held_out_per_sequence: dict[str, dict[str, float]] = field(default_factory=dict)
    reference_in_sample: dict[str, float] = field(default_factory=dict)
    """The reference configuration (the candidates' base in ``default_in_sample``), all sequences."""

    @property
    def gain(self) -> dict[str, float]:
        """Held-out figures minus the baseline's."""
        return {k: self.held_out[k] - self.baseline[k] for k in ("HOTA", "IDF1", "MOTA", "AssA", "DetA", "IDSW")}


def run_ablation_cv(
    res: TrackCVResult,
    ideas: Mapping[str, Mapping[str, Sequence[Any]]] | None = None,
    *,
    workers: int = 2,
    cache_dir: str | Path | None = None,
    reference: Mapping[str, Any] | None = None,
) -> list[AblationResult]:
    """Each idea of ``ideas`` (default :data:`ABLATION_GRIDS`: name -> grid of config switches) under the
    folds of ``res`` (a :func:`run_track_cv` result): for each held-out sequence, every candidate of the
    idea's grid is put on top of that fold's own base choice, the candidate with the best HOTA combined
    over the *other* sequences is chosen, and scored on the held-out one. The held-out figures combine
    the folds; the baseline is ``res``'s cross-validated figures (the base choices alone), from the same
    cached scores. Also scores each candidate on the default configuration (with ``reference``'s
    overrides, default none) over all sequences."""
    from robosight.track.trackeval_run import combine_scores

    ideas = dict(ABLATION_GRIDS if ideas is None else ideas)
    ref = dict(reference or {})
    cache = ScoreCache(cache_dir)
    names = res.sequences
    base_choices = sorted({f.choice for f in res.folds})
    plan: dict[str, tuple[list[dict[str, Any]], list[tuple[dict[str, Any], None]]]] = {}
    for name, g in ideas.items():
        if not g or any(len(v) == 0 for v in g.values()):
            raise InputError(f"ablation {name!r}: the grid has no configurations")
        cands = grid_configs(g)
        for c in cands:
            make_config(c)
        jobs = [({**res.grid[b], **c}, None) for b in base_choices for c in cands] + [({**ref, **c}, None) for c in cands]
        jobs.append((dict(ref), None))
        plan[name] = (cands, jobs)
    every = [j for _, jobs in plan.values() for j in jobs]
    res.scored += score_missing(cache, res.data_dir, every, res.max_gap, workers)
    out: list[AblationResult] = []
    for name, (cands, _) in plan.items():
        scores = {(b, i): cache[cache_key({**res.grid[b], **c}, None, res.max_gap)]
                  for b in base_choices for i, c in enumerate(cands)}
        chosen: dict[str, int] = {}
        counts: dict[str, Any] = {}
        per_seq: dict[str, dict[str, float]] = {}
        for f in res.folds:
            train = [n for n in names if n != f.sequence]
            best = max(range(len(cands)), key=lambda i: (
                combine_scores({n: scores[(f.choice, i)]["counts"][n] for n in train})["HOTA"], -i))
            chosen[f.sequence] = best
            counts[f.sequence] = scores[(f.choice, best)]["counts"][f.sequence]
            per_seq[f.sequence] = scores[(f.choice, best)]["per_sequence"][f.sequence]
        default_in = [combine_scores(cache[cache_key({**ref, **c}, None, res.max_gap)]["counts"]) for c in cands]
        ref_in = combine_scores(cache[cache_key(ref, None, res.max_gap)]["counts"])
        out.append(AblationResult(name, cands, chosen, combine_scores(counts), res.cross_validated, default_in, per_seq,
                                  ref_in))
    return out


def format_ablation_report(res: TrackCVResult, ablations: Sequence[AblationResult],
                           synthetic: Sequence[Mapping[str, Any]] = ()) -> str:
    """Markdown: one row per idea (grid, folds' choices, held-out HOTA/IDF1/IDSW against the baseline),
    the candidates on the default in-sample, and the synthetic check rows given."""
    b = res.cross_validated
    lines = [
        (f"Baseline: each fold's choice of the {len(res.grid)}-configuration grid, held out: HOTA {b['HOTA']:.2f}, "
         f"IDF1 {b['IDF1']:.2f}, IDSW {b['IDSW']:.0f}. Each idea's parameter is chosen per fold on the other "
         f"{len(res.sequences) - 1} sequences, on top of that fold's base choice."),
        "",
        "| idea | parameter grid | folds' choices | held-out HOTA | Δ HOTA | held-out IDF1 | Δ IDF1 | IDSW | Δ MOTA |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for a in ablations:
        grid = "; ".join(describe(c) for c in a.candidates)
        chosen = Counter(a.chosen.values())
        ch = ", ".join(f"{describe(a.candidates[i])} ×{n}" for i, n in chosen.most_common())
        g = a.gain
        lines.append(f"| {a.name} | {grid} | {ch} | {a.held_out['HOTA']:.2f} | {g['HOTA']:+.2f} | "
                     f"{a.held_out['IDF1']:.2f} | {g['IDF1']:+.2f} | {a.held_out['IDSW']:.0f} ({g['IDSW']:+.0f}) | "
                     f"{g['MOTA']:+.2f} |")
    d = ablations[0].reference_in_sample if ablations else res.default_in_sample
    lines += ["", (f"Each candidate on the reference default, all sequences (in-sample; the reference: HOTA "
                   f"{d['HOTA']:.2f}, IDF1 {d['IDF1']:.2f}, IDSW {d['IDSW']:.0f}):"), "",
              "| idea | candidate | HOTA | IDF1 | MOTA | IDSW |", "|---|---|---|---|---|---|"]
    for a in ablations:
        for c, r in zip(a.candidates, a.default_in_sample):
            lines.append(f"| {a.name} | {describe(c)} | {r['HOTA']:.2f} | {r['IDF1']:.2f} | {r['MOTA']:.2f} | "
                         f"{r['IDSW']:.0f} |")
    if synthetic:
        lines += ["", "Synthetic box scenes (exact ground truth), each candidate on the reference default:", "",
                  "| scene | configuration | ID switches | recall | false-positive rows |", "|---|---|---|---|---|"]
        for row in synthetic:
            lines.append(f"| {row['scene']} | {row['config']} | {row['idsw']} | {row['recall']:.3f} | {row['false']} |")
    return "\n".join(lines)


def ablation_report(mot_dir: str | Path | None = None, names: Sequence[str] | None = None, *, workers: int = 2,
                    cache_dir: str | Path | None = None, synthetic: bool = True) -> str:
    """The baseline cross-validation (:func:`run_track_cv`, no offline rows or fixed ablations), then
    :func:`run_ablation_cv` on the ideas ``names`` (default all of :data:`ABLATION_GRIDS`) and, with
    ``synthetic``, the synthetic check of every candidate: :func:`format_ablation_report` with a last
    line of how long it took. :class:`InputError` for an unknown idea."""
    unknown = [n for n in (names or ()) if n not in ABLATION_GRIDS]
    if unknown:
        raise InputError(f"unknown ablation {unknown[0]!r}: choose from {', '.join(ABLATION_GRIDS)}")
    t0 = time.perf_counter()
    ref = ABLATION_REFERENCE
    grid = {**DEFAULT_GRID, **{k: (v,) for k, v in ref.items()}}
    res = run_track_cv(mot_dir, grid, workers=workers, cache_dir=cache_dir, offline=(), ablations={},
                       synthetic=False)
    ideas = {n: ABLATION_GRIDS[n] for n in (names or ABLATION_GRIDS)}
    abl = run_ablation_cv(res, ideas, workers=workers, cache_dir=cache_dir, reference=ref)
    synth: list[dict[str, Any]] = []
    if synthetic:
        cands: dict[str, Mapping[str, Any]] = {"reference": ref}
        for a in abl:
            for c in a.candidates:
                cands[f"{a.name}: {describe(c)}"] = {**ref, **c}
        synth = synthetic_check(cands)
    return (format_ablation_report(res, abl, synth)
            + f"\n\n{time.perf_counter() - t0:.0f} s with {workers} worker(s), {res.scored} configuration(s) "
            "scored in this run (the others from the cache)\n")


def ablation_main(argv: Sequence[str] | None = None) -> None:
    """``python -m robosight.bench.track_ablation --ablation biou --ablation oru ...``: prints
    :func:`ablation_report` (``robosight bench track-cv --ablation ...`` is the same)."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m robosight.bench.track_ablation", description=ablation_main.__doc__)
    ap.add_argument("--mot-dir", default=None)
    ap.add_argument("--ablation", action="append", choices=sorted(ABLATION_GRIDS), default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache-dir", default=None)
    ap.add_argument("--no-synthetic", action="store_true")
    args = ap.parse_args(argv)
    print(ablation_report(args.mot_dir, args.ablation, workers=args.workers, cache_dir=args.cache_dir,
                          synthetic=not args.no_synthetic), end="")


if __name__ == "__main__":
    ablation_main()
