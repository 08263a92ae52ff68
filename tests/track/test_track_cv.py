"""Leave-one-sequence-out cross-validation (robosight.bench.track_cv) on small synthetic MOT folders, and
the NSA Kalman switch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robosight.errors import InputError, ParameterError
from robosight.track import BoTSORT, BoTSORTConfig, BoxKalman

SEQINFO = """[Sequence]
name={name}
imDir=img1
frameRate=25
seqLength={length}
imWidth=800
imHeight=450
imExt=.jpg
"""


def write_synthetic_mot(root: Path, name: str, seed: int, length: int = 60) -> None:
    """A BoxScene as a MOT15-style sequence: 10-column ground truth and noisy detections."""
    from robosight.synth.boxes import BoxScene

    scene = BoxScene(8, length, image_size=(800, 450), seed=seed, boundary="bounce", n_occluders=2,
                     width_px=(20.0, 40.0), height_px=(40.0, 90.0), speed_px=(1.0, 4.0))
    rng = np.random.default_rng(seed)
    seq = root / name
    (seq / "gt").mkdir(parents=True)
    (seq / "det").mkdir()
    (seq / "seqinfo.ini").write_text(SEQINFO.format(name=name, length=length))
    gt, det = [], []
    for i in range(length):
        t = scene.truth(i)
        for tid, b in zip(t.ids.tolist(), t.xyxy.tolist()):
            gt.append(f"{i + 1},{tid},{b[0]:.2f},{b[1]:.2f},{b[2] - b[0]:.2f},{b[3] - b[1]:.2f},1,-1,-1,-1")
        d = scene.detections(i, rng, miss_rate=0.15, fp_rate=0.5, box_noise_px=2.0)
        for b, c in zip(d.xyxy.tolist(), d.confidence.tolist()):
            det.append(f"{i + 1},-1,{b[0]:.2f},{b[1]:.2f},{b[2] - b[0]:.2f},{b[3] - b[1]:.2f},{c:.4f},-1,-1,-1")
    (seq / "gt" / "gt.txt").write_text("\n".join(gt) + "\n")
    (seq / "det" / "det.txt").write_text("\n".join(det) + "\n")


@pytest.fixture(scope="module")
def mot_folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("mot")
    for k in range(3):
        write_synthetic_mot(root, f"Synth-{k + 1:02d}", seed=10 + k)
    return root


GRID = {"min_hits": (1, 3), "max_age": (2, 30)}


def test_each_fold_picks_the_best_on_the_other_sequences_and_cv_scores_the_held_out_tracks(mot_folder, tmp_path):
    pytest.importorskip("trackeval")
    from robosight.bench.track_cv import (
        format_track_cv_report,
        run_track_cv,
        track_sequences,
    )
    from robosight.track.evaluate import score_mot
    from robosight.track.mot import list_sequences

    res = run_track_cv(mot_folder, GRID, workers=1, cache_dir=tmp_path / "cache", offline=("linear",),
                       ablations={"NSA Kalman": {"nsa_kalman": True}}, synthetic=False)
    seqs = {s.name: s for s in list_sequences(mot_folder)}
    assert [f.sequence for f in res.folds] == sorted(seqs)
    assert len(res.grid) == 4 and len(res.in_sample) == 4
    tracks = [track_sequences(mot_folder, c) for c in res.grid]
    for fold in res.folds:
        train = [seqs[n] for n in seqs if n != fold.sequence]
        hota = [score_mot(train, {s.name: t[s.name] for s in train}).combined["HOTA"] for t in tracks]
        assert hota[fold.choice] == pytest.approx(max(hota))
        assert fold.train["HOTA"] == pytest.approx(max(hota))
    # The cross-validated figures are those of the held-out tracks scored together.
    held = {f.sequence: tracks[f.choice][f.sequence] for f in res.folds}
    direct = score_mot(list(seqs.values()), held).combined
    for key in ("HOTA", "IDF1", "MOTA", "IDSW"):
        assert res.cross_validated[key] == pytest.approx(direct[key])
    labels = [r[0] for r in res.rows]
    assert any("offline linear" in s for s in labels) and any("NSA Kalman" in s for s in labels)
    report = format_track_cv_report(res)
    assert "cross-validated" in report and "| Synth-01 |" in report
    # A second run reads every configuration from the cache.
    again = run_track_cv(mot_folder, GRID, workers=1, cache_dir=tmp_path / "cache", offline=("linear",),
                         ablations={"NSA Kalman": {"nsa_kalman": True}}, synthetic=False)
    assert again.cross_validated == res.cross_validated


def test_combine_scores_equals_scoring_the_sequences_together(mot_folder):
    pytest.importorskip("trackeval")
    from robosight.bench.track_cv import track_sequences
    from robosight.track.evaluate import score_mot
    from robosight.track.mot import list_sequences
    from robosight.track.trackeval_run import combine_scores

    seqs = list_sequences(mot_folder)
    tracks = track_sequences(mot_folder, {})
    whole = score_mot(seqs, tracks)
    assert combine_scores(whole.extra["trackeval"]) == pytest.approx(whole.combined)
    two = score_mot(seqs[:2], {s.name: tracks[s.name] for s in seqs[:2]})
    assert combine_scores({s.name: whole.extra["trackeval"][s.name] for s in seqs[:2]}) == pytest.approx(two.combined)
    with pytest.raises(InputError):
        combine_scores({})


def test_bad_cv_arguments_are_refused(mot_folder):
    from robosight.bench.track_cv import run_track_cv

    with pytest.raises(InputError, match="unknown BoTSORTConfig"):
        run_track_cv(mot_folder, {"no_such_field": (1,)}, synthetic=False)
    with pytest.raises(InputError, match="no configurations"):
        run_track_cv(mot_folder, {"min_hits": ()}, synthetic=False)
    with pytest.raises(InputError, match="offline"):
        run_track_cv(mot_folder, GRID, offline=("cubic",), synthetic=False)
    with pytest.raises(ParameterError):
        run_track_cv(mot_folder, {"min_hits": (0,)}, synthetic=False)


def test_nsa_noise_scale_pulls_the_state_towards_confident_boxes():
    from robosight.track.kalman import NSA_MIN_SCALE, nsa_noise_scale

    kf = BoxKalman("xywh")
    mean, cov = kf.initiate(np.array([[0, 0, 20, 40], [0, 0, 20, 40]], float))
    mean, cov = kf.predict(mean, cov)
    box = np.array([[6, 0, 26, 40], [6, 0, 26, 40]], float)
    plain, _ = kf.update(mean, cov, box)
    same, _ = kf.update(mean, cov, box, noise_scale=np.ones(2))
    np.testing.assert_array_equal(plain, same)
    scaled, _ = kf.update(mean, cov, box, noise_scale=nsa_noise_scale([0.9, 0.2]))
    target = 16.0  # the measured centre x
    assert abs(scaled[0, 0] - target) < abs(scaled[1, 0] - target) < abs(plain[0, 0] - target)
    assert nsa_noise_scale([1.0, 0.0]).tolist() == [NSA_MIN_SCALE, 1.0]
    with pytest.raises(InputError):
        kf.update(mean, cov, box, noise_scale=[1.0, 0.0])


def test_nsa_kalman_tracker_switch_changes_the_filtered_boxes():
    from robosight.bench.track import synthetic_frames

    frames = synthetic_frames(10, 60)[0]
    ref = BoTSORT(BoTSORTConfig(output_box="filtered"))
    nsa = BoTSORT(BoTSORTConfig(output_box="filtered", nsa_kalman=True))
    differ = False
    for d in frames:
        o_ref, o_nsa = ref.update(d), nsa.update(d)
        if len(o_ref) == len(o_nsa) and not np.array_equal(o_ref.xyxy, o_nsa.xyxy):
            differ = True
    assert differ
    with pytest.raises(ParameterError, match="nsa_kalman"):
        BoTSORTConfig(nsa_kalman=1)  # type: ignore[arg-type]


def test_selecting_on_offline_scores_scores_every_configuration_post_processed(mot_folder):
    pytest.importorskip("trackeval")
    from robosight.bench.track_cv import run_track_cv, track_sequences
    from robosight.track.evaluate import score_mot
    from robosight.track.mot import list_sequences

    res = run_track_cv(mot_folder, {"min_hits": (1, 3)}, workers=1, mode="linear", offline=(), ablations={},
                       synthetic=False)
    assert all(label.startswith("offline linear: ") for label, _, _ in res.rows)
    seqs = list_sequences(mot_folder)
    direct = score_mot(seqs, track_sequences(mot_folder, res.grid[1], offline="linear")).combined
    assert res.in_sample[1]["HOTA"] == pytest.approx(direct["HOTA"])
    with pytest.raises(InputError, match="offline"):
        run_track_cv(mot_folder, {"min_hits": (1, 3)}, mode="spline", offline=(), synthetic=False)


def test_ablation_cv_chooses_each_folds_parameter_on_the_other_sequences(mot_folder, tmp_path):
    pytest.importorskip("trackeval")
    from robosight.bench.track_ablation import format_ablation_report, run_ablation_cv
    from robosight.bench.track_cv import run_track_cv, track_sequences
    from robosight.track.evaluate import score_mot
    from robosight.track.mot import list_sequences

    res = run_track_cv(mot_folder, GRID, workers=1, cache_dir=tmp_path / "cache", offline=(), ablations={},
                       synthetic=False)
    ideas = {"biou": {"buffer_ratio": (0.1, 0.3)}}
    (abl,) = run_ablation_cv(res, ideas, workers=1, cache_dir=tmp_path / "cache")
    assert abl.baseline == res.cross_validated
    seqs = {s.name: s for s in list_sequences(mot_folder)}
    held = {}
    for fold in res.folds:
        train = [seqs[n] for n in seqs if n != fold.sequence]
        tracks = [track_sequences(mot_folder, {**res.grid[fold.choice], **c}) for c in abl.candidates]
        hota = [score_mot(train, {s.name: t[s.name] for s in train}).combined["HOTA"] for t in tracks]
        assert hota[abl.chosen[fold.sequence]] == pytest.approx(max(hota))
        held[fold.sequence] = tracks[abl.chosen[fold.sequence]][fold.sequence]
    direct = score_mot(list(seqs.values()), held).combined
    for key in ("HOTA", "IDF1", "IDSW"):
        assert abl.held_out[key] == pytest.approx(direct[key])
    assert abl.gain["HOTA"] == pytest.approx(abl.held_out["HOTA"] - res.cross_validated["HOTA"])
    report = format_ablation_report(res, [abl])
    assert "| biou | buffer_ratio=0.1; buffer_ratio=0.3 |" in report


def test_bench_track_cv_ablation_names_are_checked_before_any_work(capsys, tmp_path):
    from robosight.cli import main

    assert main(["bench", "track-cv", "--ablation", "nope", "--mot-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--ablation must be all or one of biou" in err and "ocm" in err


def test_offline_mode_names_parse_to_the_linking_and_interpolation_steps():
    from robosight.bench.track_cv import offline_steps
    from robosight.bench.track_link import candidate_modes

    assert offline_steps("gsi") == (None, {"smooth": 10.0})
    assert offline_steps("link80x0.5x0.5+gsi") == ({"max_gap": 80, "max_distance": 0.5, "distinct": 0.5}, {"smooth": 10.0})
    assert offline_steps("link40x1.0+linear") == ({"max_gap": 40, "max_distance": 1.0, "distinct": None}, {"smooth": None})
    for bad in ("spline", "link80+gsi", "linkAxB+gsi", "link80x0.5+spline"):
        with pytest.raises(InputError, match="offline mode"):
            offline_steps(bad)
    modes = candidate_modes({"max_gap": (40,), "max_distance": (0.5, 1.0), "distinct": (None, 0.5)})
    assert modes == ["gsi", "link40x0.5+gsi", "link40x0.5x0.5+gsi", "link40x1.0+gsi", "link40x1.0x0.5+gsi"]


def test_link_cv_chooses_each_folds_linking_on_the_other_sequences(mot_folder, tmp_path):
    pytest.importorskip("trackeval")
    from robosight.bench.track_cv import ScoreCache, cache_key
    from robosight.bench.track_link import format_link_report, run_link_cv
    from robosight.track.trackeval_run import combine_scores

    grid = {"max_gap": (10, 40), "max_distance": (0.5, 2.0), "distinct": (None,)}
    res = run_link_cv(mot_folder, grid, workers=1, cache_dir=tmp_path / "c", synthetic=False)
    cache = ScoreCache(tmp_path / "c")
    counts = {m: cache[cache_key({}, m, 20)]["counts"] for m in res.modes}
    for name in res.sequences:
        others = [n for n in res.sequences if n != name]
        best = max(combine_scores({n: counts[m][n] for n in others})["HOTA"] for m in res.modes)
        assert combine_scores({n: counts[res.chosen[name]][n] for n in others})["HOTA"] == pytest.approx(best)
    held = combine_scores({n: counts[res.chosen[n]][n] for n in res.sequences})
    assert res.held_out["HOTA"] == pytest.approx(held["HOTA"])
    from robosight.bench.track_cv import track_sequences
    from robosight.track.evaluate import score_mot
    from robosight.track.mot import list_sequences

    direct = score_mot(list_sequences(mot_folder), track_sequences(mot_folder, {}, offline="link40x2.0+gsi")).combined
    assert res.in_sample["link40x2.0+gsi"]["HOTA"] == pytest.approx(direct["HOTA"])
    text = format_link_report(res)
    assert "held out" in text and "link40x2.0+gsi" in text and res.scored == len(res.modes) + 1
