"""Leave-one-sequence-out cross-validation of the default tracker's settings on MOT15-train.

For each of the sequences, the configuration of a small grid with the best HOTA on the *other* sequences
(TrackEval's combined HOTA over them) is chosen and scored on the held-out one. The cross-validated
figures combine the held-out scores of all folds, each sequence tracked with its own fold's choice
(exactly the figures of scoring the concatenation of those tracks: TrackEval combines sequences by
summing their counts, see :func:`robosight.track.trackeval_run.combine_scores`). They are reported beside the
in-sample figure of the current default, which was chosen by looking at all sequences.

Cost: the tracker runs once per configuration per sequence and each sequence is scored once per
configuration; every fold's choice is then a sum over cached per-sequence counts. ``workers`` processes
share the grid; ``cache_dir`` keeps the per-configuration counts between runs (keyed by the full
configuration and the offline mode; clear it when the tracker's code changes).

Also measured, in the same run: the offline post-processing of :mod:`robosight.track.offline` (linear and
Gaussian-smoothed gap interpolation) and one-setting ablations, each both on the default (in-sample) and
on the folds' own choices (held out); and the candidate defaults on synthetic box scenes (occlusion,
panning camera, crowd) with exact ground truth.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np

from robosight.detect.detections import Detections
from robosight.errors import InputError

DEFAULT_GRID: dict[str, tuple[Any, ...]] = {
    "high_threshold": (0.5, 0.6, 0.7),
    "new_track_threshold": (0.7, 0.8),
    "match_threshold": (0.2, 0.3),
    "second_match_threshold": (0.3, 0.5),
    "min_hits": (2, 3),
    "max_age": (30, 60),
}
"""The grid over :class:`~robosight.track.BoTSORTConfig` fields (96 configurations): the first-stage
confidence split, the birth confidence, the least (IoU × confidence) of a first-stage match and least IoU
of a second-stage (low-score) match, confirmation hits and coasting frames. It contains the current
default (0.6, 0.7, 0.2, 0.5, 3, 30)."""

OFFLINE_MODES: dict[str, dict[str, Any]] = {
    "linear": {"smooth": None},
    "gsi": {"smooth": 10.0},
}
"""Offline post-processing modes: keyword arguments of :func:`robosight.track.offline.interpolate_tracks`
(``max_gap`` comes from :func:`run_track_cv`). A name ``"link{G}x{D}[x{R}]+{mode}"`` (``link80x0.5x0.5+gsi``)
first links tracklets (:func:`robosight.track.offline.link_tracklets` with ``max_gap`` G, ``max_distance``
D and ``distinct`` R, None where not given), then runs ``mode``; see :func:`offline_steps`."""


def offline_steps(name: str) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    """(:func:`~robosight.track.offline.link_tracklets` keyword arguments or None, those of
    :func:`~robosight.track.offline.interpolate_tracks`) of the offline mode ``name``; :class:`InputError`
    for an unknown one."""
    link: dict[str, Any] | None = None
    rest = name
    if name.startswith("link") and "+" in name:
        head, rest = name.split("+", 1)
        try:
            gap, dist, *distinct = head[4:].split("x")
            link = {"max_gap": int(gap), "max_distance": float(dist),
                    "distinct": float(distinct[0]) if distinct else None}
        except ValueError:
            raise InputError(f"offline mode {name!r}: write the linking as link<max_gap>x<max_distance>+<mode>") from None
    if rest not in OFFLINE_MODES:
        raise InputError(f"unknown offline mode {name!r}; choose from {', '.join(OFFLINE_MODES)} "
                         "(optionally after link<max_gap>x<max_distance>+)")
    return link, OFFLINE_MODES[rest]

DEFAULT_ABLATIONS: dict[str, dict[str, Any]] = {"NSA Kalman": {"nsa_kalman": True}}
"""Ablations, by name: :class:`~robosight.track.BoTSORTConfig` overrides applied on top of the default
(in-sample) and of each fold's choice (held out)."""

def make_config(overrides: Mapping[str, Any]) -> Any:
    from robosight.track import BoTSORTConfig

    return BoTSORTConfig(**dict(overrides))


_OFF_VALUES: dict[str, float] = {"buffer_ratio": 0.0, "max_age_confidence_power": 0.0}
"""Numeric switches and the value that turns them off (left out of the cache key, as False and None are)."""


def cache_key(overrides: Mapping[str, Any], offline: str | None, max_gap: int) -> str:
    # Switches that are off (False / None / their _OFF_VALUES entry) are left out, so adding an
    # off-by-default field to the config keeps the cached results of the configurations measured before.
    full = {k: v for k, v in asdict(make_config(overrides)).items()
            if v is not False and v is not None and not (k in _OFF_VALUES and v == _OFF_VALUES[k])}
    text = json.dumps({"config": full, "offline": offline, "max_gap": max_gap if offline else None},
                      sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


# --- worker side ------------------------------------------------------------------------------------------

_SEQS: dict[str, Any] = {}


def mot_sequences(data_dir: str) -> tuple[list[Any], dict[str, list[Detections]]]:
    """The sequences and their detections, read once per process."""
    if data_dir not in _SEQS:
        from robosight.track.mot import list_sequences

        seqs = list_sequences(data_dir)
        _SEQS[data_dir] = (seqs, {s.name: s.detections() for s in seqs})
    return _SEQS[data_dir]  # type: ignore[no-any-return]


def track_sequences(data_dir: str | Path, overrides: Mapping[str, Any], offline: str | None = None,
                    max_gap: int = 20) -> dict[str, list[Detections]]:
    """A fresh BoT-SORT with ``overrides`` over each sequence of ``data_dir`` (their public detections),
    post-processed by the named :data:`OFFLINE_MODES` entry if ``offline``: tracks by sequence name."""
    from robosight.track import BoTSORT
    from robosight.track.evaluate import run_tracker
    from robosight.track.offline import interpolate_tracks, link_tracklets

    seqs, dets = mot_sequences(str(data_dir))
    cfg = make_config(overrides)
    link, interpolation = offline_steps(offline) if offline is not None else (None, {})
    out: dict[str, list[Detections]] = {}
    for s in seqs:
        tracks = run_tracker(BoTSORT(cfg), dets[s.name])[0]
        if link is not None:
            tracks = link_tracklets(tracks, **link)
        if offline is not None:
            tracks = interpolate_tracks(tracks, max_gap=max_gap, **interpolation)
        out[s.name] = tracks
    return out


def score_job(job: tuple[str, dict[str, Any], str | None, int]) -> dict[str, Any]:
    """TrackEval's per-sequence counts and figures of one configuration on every sequence."""
    from robosight.track.evaluate import score_mot

    data_dir, overrides, offline, max_gap = job
    seqs, _ = mot_sequences(data_dir)
    tracks = track_sequences(data_dir, overrides, offline, max_gap)
    scores = score_mot(seqs, tracks)
    return {"counts": scores.extra["trackeval"], "per_sequence": scores.per_sequence}


# --- results ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CVFold:
    """One fold: the held-out ``sequence``, the grid index ``choice`` chosen on the others, its combined
    ``train`` figures there and its ``held_out`` figures on the sequence."""

    sequence: str
    choice: int
    train: dict[str, float]
    held_out: dict[str, float]


@dataclass
class TrackCVResult:
    """What :func:`run_track_cv` measured. ``grid`` holds each configuration's overrides of
    :class:`~robosight.track.BoTSORTConfig`; ``in_sample[i]`` is configuration ``i`` combined over all
    sequences; ``rows`` are the summary table's rows (label, figures, note)."""

    data_dir: str
    sequences: list[str]
    grid: list[dict[str, Any]]
    default_index: int | None
    in_sample: list[dict[str, float]]
    default_in_sample: dict[str, float]
    folds: list[CVFold]
    cross_validated: dict[str, float]
    most_often: int
    choice_counts: dict[int, int]
    rows: list[tuple[str, dict[str, float], str]] = field(default_factory=list)
    synthetic: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0
    workers: int = 1
    max_gap: int = 20
    default_per_sequence: dict[str, dict[str, float]] = field(default_factory=dict)
    scored: int = 0
    """Configurations (with their offline mode) scored in this run; the others came from the cache."""

    @property
    def best_mean_held_out(self) -> int:
        """The fold choice with the best mean held-out HOTA over the folds that chose it."""
        by: dict[int, list[float]] = {}
        for f in self.folds:
            by.setdefault(f.choice, []).append(f.held_out["HOTA"])
        return max(by, key=lambda i: (float(np.mean(by[i])), -i))


def score_missing(cache: Any, data_dir: Any, jobs: Sequence[tuple[Mapping[str, Any], str | None]], max_gap: int,
                  workers: int) -> int:
    """Score the ``(overrides, offline mode)`` jobs that ``cache`` lacks (in ``workers`` processes) and
    store them; returns how many were scored."""
    keys = [cache_key(o, m, max_gap) for o, m in jobs]
    todo = {k: (data_dir, dict(o), m, max_gap) for k, (o, m) in zip(keys, jobs) if k not in cache}
    if todo:
        items = list(todo.items())
        if workers == 1 or len(items) == 1:
            done = [score_job(j) for _, j in items]
        else:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                done = list(pool.map(score_job, [j for _, j in items], chunksize=1))
        for (k, _), d in zip(items, done):
            cache[k] = d
    return len(todo)


def grid_configs(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """Every combination of ``grid``'s values (field name -> values), in order, as override dicts."""
    names = list(grid)
    return [dict(zip(names, values)) for values in product(*(grid[n] for n in names))]


def run_track_cv(  # noqa: C901
    data_dir: str | Path | None = None,
    grid: Mapping[str, Sequence[Any]] | None = None,
    *,
    workers: int = 2,
    cache_dir: str | Path | None = None,
    offline: Sequence[str] = ("linear", "gsi"),
    max_gap: int = 20,
    ablations: Mapping[str, Mapping[str, Any]] | None = None,
    synthetic: bool = True,
    mode: str | None = None,
) -> TrackCVResult:
    """Leave-one-sequence-out cross-validation of BoT-SORT settings over ``grid`` (default
    :data:`DEFAULT_GRID`) on the MOT sequences of ``data_dir`` (default MOT15-train beside the
    repository), scored with TrackEval; see the module docstring. ``offline`` names
    :data:`OFFLINE_MODES` to measure (``max_gap`` frames), ``ablations`` (default
    :data:`DEFAULT_ABLATIONS`) config overrides to measure; ``synthetic`` also runs
    :func:`synthetic_check` on the default and the most often chosen configuration. ``mode`` names an
    :data:`OFFLINE_MODES` entry applied to every configuration's tracks before scoring (the selection is
    then made on offline scores; give ``offline=()`` with it); ``None`` selects on online scores.

    Raises :class:`InputError` for an empty grid, an unknown field or offline mode, ``workers`` < 1, or
    fewer than 3 sequences; the errors of :func:`robosight.track.evaluate.score_mot`."""
    from robosight.bench.track import MOT15_DIR
    from robosight.track import BoTSORTConfig
    from robosight.track.mot import list_sequences
    from robosight.track.trackeval_run import combine_scores

    t0 = time.perf_counter()
    data = str(Path(data_dir) if data_dir is not None else MOT15_DIR)
    if grid is not None and (not grid or any(len(v) == 0 for v in grid.values())):
        raise InputError("the grid has no configurations (give each field at least one value)")
    configs = grid_configs(DEFAULT_GRID if grid is None else grid)
    fields = set(asdict(BoTSORTConfig()))
    bad = sorted({k for c in configs for k in c if k not in fields})
    if bad:
        raise InputError(f"grid: unknown BoTSORTConfig field(s) {', '.join(bad)}")
    for c in configs:
        make_config(c)  # validates every value before anything runs
    for m in (*offline, *([mode] if mode is not None else [])):
        offline_steps(m)  # InputError for an unknown mode
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"workers must be an integer >= 1, got {workers!r}")
    ablations = dict(DEFAULT_ABLATIONS if ablations is None else ablations)
    names = [s.name for s in list_sequences(data)]
    if len(names) < 3:
        raise InputError(f"cross-validation needs at least 3 sequences, {data} has {len(names)}")

    cache = ScoreCache(cache_dir)
    scored = 0

    def score_all(jobs: list[tuple[dict[str, Any], str | None]]) -> list[dict[str, Any]]:
        nonlocal scored
        scored += score_missing(cache, data, jobs, max_gap, workers)
        return [cache[cache_key(o, m, max_gap)] for o, m in jobs]

    grid_res = score_all([(c, mode) for c in configs])
    default_full = asdict(BoTSORTConfig())
    default_index = next((i for i, c in enumerate(configs) if asdict(make_config(c)) == default_full), None)
    default_res = score_all([({}, mode)])[0]
    in_sample = [combine_scores(r["counts"]) for r in grid_res]

    folds: list[CVFold] = []
    for held in names:
        train = [n for n in names if n != held]
        train_scores = [combine_scores({n: r["counts"][n] for n in train}) for r in grid_res]
        best = max(range(len(configs)), key=lambda i: (train_scores[i]["HOTA"], -i))
        folds.append(CVFold(held, best, train_scores[best], grid_res[best]["per_sequence"][held]))
    cv = combine_scores({f.sequence: grid_res[f.choice]["counts"][f.sequence] for f in folds})
    counts = Counter(f.choice for f in folds)
    most = max(counts, key=lambda i: (counts[i], in_sample[i]["HOTA"], -i))

    def held_out(overrides: Mapping[str, Any], post: str | None) -> dict[str, float]:
        """The folds' choices with ``overrides`` on top, post-processed by ``post``, held out."""
        choices = sorted({f.choice for f in folds})
        res = dict(zip(choices, score_all([({**configs[i], **overrides}, post) for i in choices])))
        return combine_scores({f.sequence: res[f.choice]["counts"][f.sequence] for f in folds})

    tag = "" if mode is None else f"offline {mode}: "
    rows: list[tuple[str, dict[str, float], str]] = [
        (f"{tag}current default, in-sample", combine_scores(default_res["counts"]), "tuned on all sequences"),
        (f"{tag}best grid configuration, in-sample", max(in_sample, key=lambda r: r["HOTA"]), "optimistic"),
        (f"{tag}most often chosen (#{most}), in-sample", in_sample[most], f"chosen in {counts[most]} folds"),
        (f"{tag}cross-validated (each fold's choice), held out", cv, "not tuned on the scored sequence"),
    ]
    for om in offline:
        rows.append((f"current default + offline {om}, in-sample",
                     combine_scores(score_all([({}, om)])[0]["counts"]), f"max_gap {max_gap}"))
        rows.append((f"cross-validated + offline {om}, held out", held_out({}, om),
                     "the folds' online choices, post-processed"))
    for name, over in ablations.items():
        rows.append((f"{tag}current default + {name}, in-sample",
                     combine_scores(score_all([(dict(over), mode)])[0]["counts"]), "ablation"))
        rows.append((f"{tag}cross-validated + {name}, held out", held_out(over, mode),
                     "ablation on the folds' choices"))

    synth: list[dict[str, Any]] = []
    if synthetic:
        cands: dict[str, Mapping[str, Any]] = {"current default": {}}
        if asdict(make_config(configs[most])) != default_full:
            cands[f"most often chosen (#{most})"] = configs[most]
        for name, over in ablations.items():
            cands[f"default + {name}"] = dict(over)
        synth = synthetic_check(cands)
    return TrackCVResult(
        data_dir=data, sequences=names, grid=configs, default_index=default_index, in_sample=in_sample,
        default_in_sample=combine_scores(default_res["counts"]), folds=folds, cross_validated=cv,
        most_often=most, choice_counts=dict(counts), rows=rows, synthetic=synth,
        seconds=time.perf_counter() - t0, workers=workers, max_gap=max_gap,
        default_per_sequence=default_res["per_sequence"], scored=scored,
    )


class ScoreCache:
    """Per-configuration results in memory, and as pickles in ``folder`` if given."""

    def __init__(self, folder: str | Path | None) -> None:
        self._mem: dict[str, dict[str, Any]] = {}
        self._dir = Path(folder) if folder is not None else None
        if self._dir is not None:
            self._dir.mkdir(parents=True, exist_ok=True)

    def __contains__(self, key: str) -> bool:
        if key in self._mem:
            return True
        if self._dir is not None and (self._dir / f"{key}.pkl").exists():
            with open(self._dir / f"{key}.pkl", "rb") as fh:
                self._mem[key] = pickle.load(fh)
            return True
        return False

    def __getitem__(self, key: str) -> dict[str, Any]:
        if key not in self:
            raise KeyError(key)
        return self._mem[key]

    def __setitem__(self, key: str, value: dict[str, Any]) -> None:
        self._mem[key] = value
        if self._dir is not None:
            tmp = self._dir / f".{key}.tmp"
            with open(tmp, "wb") as fh:
                pickle.dump(value, fh)
            tmp.replace(self._dir / f"{key}.pkl")


# --- synthetic scenes -------------------------------------------------------------------------------------


def occlusion_frames(n_frames: int = 300, seed: int = 0) -> list[Detections]:
    """30 objects walking behind 4 static pillars (960x540; 5 % misses, 0.5 false positives a frame)."""
    from robosight.synth.boxes import BoxScene

    scene = BoxScene(30, n_frames, image_size=(960, 540), seed=seed, boundary="bounce", n_occluders=4,
                     width_px=(20.0, 50.0), height_px=(40.0, 110.0), speed_px=(1.0, 4.0), turn_prob=0.01)
    rng = np.random.default_rng([seed, 30, 4])
    return [scene.detections(i, rng, miss_rate=0.05, fp_rate=0.5, box_noise_px=1.5) for i in range(n_frames)]


def synthetic_scenes() -> dict[str, tuple[list[Detections], list[Any] | None]]:
    """The synthetic box scenes of the check, by name, as (detections with ``data["truth_id"]``, rendered
    frames or None): ``occlusion`` (pillars), ``panning`` (the CMC scene of ``bench track``, with its
    frames: the trackers run with ``cmc="sparse_flow"`` there), ``crowd`` (200 objects in view)."""
    from robosight.bench.track import panning_scene, synthetic_frames

    images, dets, _ = panning_scene()
    return {
        "occlusion": (occlusion_frames(), None),
        "panning (CMC)": (dets, images),
        "crowd": (synthetic_frames(200, 300)[0], None),
    }


def synthetic_check(configs: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Each named configuration (BoTSORTConfig overrides) on each :func:`synthetic_scenes` scene (with
    ``cmc="sparse_flow"`` where the scene has frames): ``idsw`` (ID switches against the truth),
    ``recall`` (fraction of the true detections output in a track) and ``false`` (output rows on
    false-positive detections)."""
    from robosight.bench.track import id_switches
    from robosight.track import BoTSORT

    rows: list[dict[str, Any]] = []
    for scene, (frames, images) in synthetic_scenes().items():
        true_rows = sum(int((d.data["truth_id"] >= 0).sum()) for d in frames)
        for name, over in configs.items():
            cmc = {"cmc": "sparse_flow"} if images is not None else {}
            tracker = BoTSORT(make_config({**over, **cmc}))
            pairs = []
            hit = false = 0
            for i, d in enumerate(frames):
                out = tracker.update(d, None if images is None else images[i])
                truth = out.data["truth_id"]
                pairs.append((truth, out.tracker_id))
                hit += int((truth >= 0).sum())
                false += int((truth < 0).sum())
            rows.append({"scene": scene, "config": name, "idsw": id_switches(pairs),
                         "recall": hit / max(true_rows, 1), "false": false})
    return rows


# --- report -------------------------------------------------------------------------------------------------


def describe(overrides: Mapping[str, Any]) -> str:
    """A configuration's overrides as ``name=value`` pairs."""
    return ", ".join(f"{k}={v}" for k, v in overrides.items()) or "(default)"


def format_track_cv_report(res: TrackCVResult) -> str:
    """Markdown: the summary table (in-sample, cross-validated, offline, ablations), the folds, the
    choices and the synthetic check."""
    from robosight.environment import environment

    lines = [
        (f"Leave-one-sequence-out cross-validation on {Path(res.data_dir).name} ({len(res.sequences)} "
         f"sequences), {len(res.grid)} BoT-SORT configurations, TrackEval (protocol from the ground truth); "
         "combined = TrackEval's combination over all frames of the sequences."),
        "",
        "| setting | HOTA | IDF1 | MOTA | AssA | DetA | IDSW | note |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, r, note in res.rows:
        lines.append(f"| {label} | {r['HOTA']:.2f} | {r['IDF1']:.2f} | {r['MOTA']:.2f} | {r['AssA']:.2f} | "
                     f"{r['DetA']:.2f} | {r['IDSW']:.0f} | {note} |")
    lines += ["", ("| held-out sequence | chosen | HOTA on the other sequences | held-out HOTA | held-out IDF1 "
                   "| current default there: HOTA | IDF1 |"), "|---|---|---|---|---|---|---|"]
    for f in res.folds:
        d = res.default_per_sequence.get(f.sequence, {"HOTA": float("nan"), "IDF1": float("nan")})
        lines.append(f"| {f.sequence} | #{f.choice} | {f.train['HOTA']:.2f} | {f.held_out['HOTA']:.2f} | "
                     f"{f.held_out['IDF1']:.2f} | {d['HOTA']:.2f} | {d['IDF1']:.2f} |")
    lines += ["", "Configurations chosen (grid index: overrides of BoTSORTConfig, folds that chose it, in-sample HOTA):", ""]
    for i, n in sorted(res.choice_counts.items(), key=lambda kv: -kv[1]):
        lines.append(f"- #{i}: {describe(res.grid[i])}: {n} fold(s), in-sample HOTA {res.in_sample[i]['HOTA']:.2f}")
    di = res.default_index
    lines.append(f"- current default: grid #{di}" if di is not None else "- current default: not in the grid")
    lines.append(f"- most often chosen: #{res.most_often}; best mean held-out HOTA: #{res.best_mean_held_out}")
    if res.synthetic:
        lines += ["", "Synthetic box scenes (exact ground truth):", "",
                  "| scene | configuration | ID switches | recall | false-positive rows |", "|---|---|---|---|---|"]
        for r in res.synthetic:
            lines.append(f"| {r['scene']} | {r['config']} | {r['idsw']} | {r['recall']:.3f} | {r['false']} |")
    env = ", ".join(f"{k} {v}" for k, v in environment(("trackeval",)).items())
    lines += ["", (f"{res.seconds:.0f} s with {res.workers} worker(s), {res.scored} configuration(s) scored in "
                   f"this run (the others from the cache); offline max_gap {res.max_gap}; {env}")]
    return "\n".join(lines)

