"""Experiments: validated hydra configs, incremental records that resume, summaries and figures,
identical results on 1 and 4 (forced CPU) devices, and sweeps through the hydra CLI."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from scipy import stats

import tactile_jax as tj

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
FIGURES = ["demo", "check_bricppf", "fig13", "fig13_paper", "fig14", "fig15", "fig16", "fig17", "fig18", "fig19", "fig20", "underwater6"]   # figA1: below
# what each figure runs at paper scale (§6.1): runs, steps, profile, database, objects
PAPER = {"fig13": (50, 40, "underwater", "paper45", ("pitcher",)),
         "fig14": (20, 40, "underwater", "paper45", ("pitcher",)),
         "fig15": (20, 40, "underwater", "paper45", ("cuboid", "nut", "sphere")),
         "fig13_paper": (50, 40, "underwater", "paper45", ("pitcher",)),
         "underwater6": (20, 40, "underwater6", "paper45", ("cuboid", "nut", "sphere")),
         "fig16": (50, 40, "underwater", "paper5", ("pitcher", "cuboid", "nut", "sphere")),
         "fig17": (20, 20, "ground", "paper45", ("pitcher", "nut", "sphere")),
         "fig18": (20, 20, "ground", "paper5", ("pitcher", "nut", "sphere")),
         # §6.2: 20 runs each; Fig. 19 spreads its 20 runs over four objects with clear edges
         "fig19": (5, 20, "ground", "edges20", ("cube_8cm", "l_bracket", "hex_prism", "u_channel")),
         "fig20": (20, 20, "ground", "edges20", ("pitcher", "teapot", "martini_glass")),
         # not a figure: issue 4's end-to-end check of the estimator
         "check_bricppf": (20, 10, "ground", "paper45", ("pitcher", "cuboid", "sphere", "nut"))}
# a tiny estimator (compiles and runs in about a minute on 2 cores)
TINY = ["estimator.n_particles=8", "estimator.ransac.n_triplets=4", "estimator.ransac.n_registrations=32",
        "estimator.eval_contacts=128", "estimator.icp_iter=4"]
TIMING = ("sec_per_run_step", "includes_compile")
SCALES = {"small": (2, 3), "medium": (5, 10)}                     # runs per object and variant, steps


def composed(*overrides) -> dict:
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return OmegaConf.to_container(compose("config", overrides=list(overrides)), resolve=True)


@pytest.mark.parametrize("fig", ["fig15", "fig16", "fig17", "underwater6"])
def test_free_space_group_sets_the_certified_free_space(fig):
    """free_space=certified (conf/free_space) turns on what it says for every variant, and
    free_space=paper leaves the paper's free space: one free-space cloud of 4 cm cubes, eq. 9 as
    written. The underwater figures choose certified in their own files; the others keep the
    paper's unless told."""
    paper = tj.experiment_from_config(composed(f"experiment={fig}", "scale=small", "free_space=paper"))
    cert = tj.experiment_from_config(composed(f"experiment={fig}", "scale=small", "free_space=certified"))
    default = tj.experiment_from_config(composed(f"experiment={fig}", "scale=small"))
    for v in paper.variants:
        assert not (v.run.fusion.approach_free or v.run.fusion.free_clearance or v.run.bricppf.free_inside)
        assert (v.run.bricppf.res_free, v.run.bricppf.lam) == (0.04, 0.02)
    for v in cert.variants:
        f, b = v.run.fusion, v.run.bricppf
        assert f.free_clearance and not f.approach_free and b.free_inside and b.inside_margin == 0.01
        assert b.res_free == f.occ_res == 0.01
        assert b.lam == pytest.approx(0.02 * (0.01 / 0.04) ** 3)
    assert default == (paper if fig == "fig17" else cert)


@pytest.mark.parametrize("scale", ["paper", "medium", "small"])
@pytest.mark.parametrize("fig", FIGURES)
def test_experiment_files_compose_and_validate(fig, scale):
    exp = tj.experiment_from_config(composed(f"experiment={fig}", f"scale={scale}"))
    assert exp.name == fig and exp.title and exp.paper
    assert set(exp.objects) <= set(tj.object_names(exp.db))
    if scale in SCALES:
        assert (exp.n_runs, exp.n_steps) == SCALES[scale]
    elif fig in PAPER:
        assert (exp.n_runs, exp.n_steps, exp.profile, exp.db, exp.objects) == PAPER[fig]
    if fig in ("fig13", "fig13_paper"):
        got = [(v.run.estimator, v.run.bricppf.ransac.n_triplets, v.run.bricppf.ransac.n_registrations)
               for v in exp.variants]
        assert got == [("batch_ransac",) + tj.PAPER_CASES[c] for c in "abcd"]
        # the paper's Batch RANSAC ranks its hypotheses unpolished; ours polishes the best 16
        assert {v.run.bricppf.ransac.refine_top for v in exp.variants} == ({0} if fig == "fig13_paper" else {16})
    if fig == "fig14":
        assert [v.run.estimator for v in exp.variants] == ["bricppf", "batch_ransac"]
        assert exp.variants[0].run.bricppf.ransac.n_triplets * exp.variants[0].run.bricppf.ransac.n_registrations == 3000
    if fig in ("fig19", "fig20"):
        r = exp.variants[0].run
        assert exp.by_parts and exp.pads == 324 and isinstance(r, tj.PartsRunConfig)
        f = r.recognition.fitting
        assert (f.n_init, f.t_matches, f.n_rounds, f.q_tries, f.k_tries) == (100, 50, 100, 50, 100)
        assert r.recognition.bricppf.n_particles == 100 and f.overlap_frac == 0.3
        assert exp.parts_scan.n_steps == {"small": 24, "medium": 60, "paper": 300}[scale]
    else:
        assert not exp.by_parts and exp.parts_scan is None
    hash(exp)                                                    # static: usable under jit


def test_parts_settings_are_checked():
    with pytest.raises(tj.ConfigError, match=r"recognition by parts goes with edge following"):
        tj.experiment_from_config(composed("estimator=parts"))
    with pytest.raises(tj.ConfigError, match=r"recognition by parts goes with edge following"):
        tj.experiment_from_config(composed("exploration=edges"))
    with pytest.raises(tj.ConfigError, match=r"sensor\.pads: edge following needs the 324-sensel pad"):
        tj.experiment_from_config(composed("experiment=fig20", "sensor=ground"))
    with pytest.raises(tj.ConfigError, match=r"estimator\.fitting\.k_trie: unknown field"):
        tj.experiment_from_config(composed("experiment=fig20", "+estimator.fitting.k_trie=3"))
    with pytest.raises(tj.ConfigError, match=r"db\.parts\.n_step: unknown field"):
        tj.experiment_from_config(composed("experiment=fig20", "+db.parts.n_step=3"))
    with pytest.raises(tj.ConfigError, match=r"exploration\.finish_part: finishing a part needs exploration\.strategy: edges"):
        tj.experiment_from_config(composed("+exploration.finish_part=true"))
    exp = tj.experiment_from_config(composed("experiment=fig20", "exploration.finish_part=true"))
    assert all(v.run.finish_part for v in exp.variants)
    assert not any(v.run.finish_part for v in tj.experiment_from_config(composed("experiment=fig20")).variants)


def test_a_variant_of_the_groups_estimator_takes_the_command_lines_overrides():
    exp = tj.experiment_from_config(composed("experiment=fig14", "estimator.rescore_top=0"))
    (b, r), = [(v.run.bricppf, v.run) for v in exp.variants if v.run.estimator == "bricppf"]
    assert b.rescore_top == 0 and b.ransac.n_triplets * b.ransac.n_registrations == 3000
    # the Batch RANSAC variant is another estimator: it keeps its own settings
    ransac, = [v.run for v in exp.variants if v.run.estimator == "batch_ransac"]
    assert ransac.bricppf.ransac.triplet_batch == 10
    f20 = tj.experiment_from_config(composed("experiment=fig20", "estimator.fitting.k_tries=7"))
    assert [v.run.recognition.fitting.k_tries for v in f20.variants] == [7, 7]
    assert [v.run.recognition.verify for v in f20.variants] == [False, True]


def test_estimator_group_carries_the_paper_defaults():
    exp = tj.experiment_from_config(composed())
    assert exp.variants[0].run.bricppf == tj.BRICPPFParams()
    exp = tj.experiment_from_config(composed("estimator=batch_ransac", "estimator.case=c"))
    r = exp.variants[0].run
    assert r.estimator == "batch_ransac" and (r.bricppf.ransac.n_triplets, r.bricppf.ransac.n_registrations) == (50, 500)


@pytest.mark.parametrize("override,message", [
    ("estimator.psi=1.5", r"estimator.*psi"),
    ("+estimator.n_particle=10", r"estimator\.n_particle: unknown field of BRICPPFParams"),
    ("estimator.ransac.n_triplets=2.5", r"estimator\.ransac\.n_triplets: expected an integer"),
    ("+estimator.ransac.w=3", r"estimator\.ransac\.w: unknown field of RansacParams"),
    ("sensor.pads=100", r"sensor\.pads: 100 is not one of"),
    ("sensor.profile=mars", r"sensor\.profile: 'mars'"),
    ("+sensor.sigma_sensl=0.01", r"sensor\.sigma_sensl: unknown field of SensorGroup"),
    ("+sensor.sigma_sensel=-1", r"sensor\.sigma_sensel: expected a finite number ≥ 0"),
    ("exploration.strategy=spiral", r"strategy"),
    ("experiment.objects=[teapott]", r"experiment\.objects: 'teapott' is not in the 'paper45' database"),
    ("experiment.n_steps=0", r"experiment\.n_steps"),
    ("+experiment.runs=3", r"experiment\.runs: unknown field of ExperimentGroup"),
    ("+fusion.cloud_cap=3", r"fusion\.cloud_cap: unknown field of FusionConfig"),
    ("+colour=red", r"colour: unknown field of ConfigTree"),
    ("db.params.fine_res=-1", r"db\.params\.fine_res: must be positive"),
    # the open-set protocol (issue 25)
    ("experiment.open_set.threshold_mm=0", r"experiment\.open_set\.threshold_mm"),
    ("experiment.open_set.unknown=[mugg]", r"experiment\.open_set\.unknown: 'mugg' is not in the 'paper45'"),
    ("experiment.open_set.unknown_folder=true", r"unknown_folder: .*no db\.folder is given"),
    ("+experiment.open_set.leave_two_out=true", r"experiment\.open_set\.leave_two_out: unknown field"),
    ("experiment.open_set.statistic=mean", r"experiment\.open_set\.statistic: 'mean' is not one of"),
    ("experiment.open_set.statistic=rms_wrist", r"statistic: rms_wrist .*add \+fusion\.grasp_ids=true"),
])
def test_bad_values_fail_at_start_naming_the_field(override, message):
    with pytest.raises(tj.ConfigError, match=message):
        tj.experiment_from_config(composed(override))


def test_an_unknown_scale_is_refused_by_hydra():
    from hydra.errors import MissingConfigException
    with pytest.raises(MissingConfigException, match="huge"):
        composed("scale=huge")


def test_command_line_overrides_win_over_the_scale():
    exp = tj.experiment_from_config(composed("experiment=fig14", "scale=small", "experiment.n_runs=3"))
    assert exp.n_runs == 3 and exp.n_steps == 3


def test_a_folder_beside_the_catalog_subset_is_one_mixed_database(monkeypatch, tmp_path):
    """``db.folder=PATH`` with the default ``db.objects=paper45`` asks for one mixed database (it
    used to load the folder alone, dropping the subset without a word); ``db=folder`` keeps the
    folder alone. What reaches load_database is recorded (the build is tested in
    tests/objects/test_database.py)."""
    import tactile_jax.experiment.config as config
    for n in ("pitcher", "cuboid", "sphere", "nut"):     # the demo's objects, as the folder's own
        (tmp_path / f"{n}.stl").write_text("")
    calls = []
    monkeypatch.setattr(config, "load_database", lambda objects=None, **kw: calls.append((objects, kw["folder"])))
    mixed = tj.experiment_from_config(composed("experiment=demo", f"db.folder={tmp_path}"))
    alone = tj.experiment_from_config(composed("experiment=demo", "db=folder", f"db.folder={tmp_path}"))
    assert (mixed.db, mixed.db_folder) == ("paper45", str(tmp_path))
    assert (alone.db, alone.db_folder) == ("folder", str(tmp_path))
    for exp in (mixed, alone):
        tj.load_experiment_database(exp, progress=False)
    assert calls == [("paper45", str(tmp_path)), (None, str(tmp_path))]


def test_leave_one_out_runs_every_variant_twice_and_parts_refuse_the_protocol():
    exp = tj.experiment_from_config(composed("experiment=demo", "experiment.open_set.leave_one_out=true"))
    assert [(v.label, v.leave_out) for v in exp.variants] == [("bricppf", False), ("bricppf · left out", True)]
    assert exp.variants[0].run == exp.variants[1].run          # one program serves both
    assert not any(v.leave_out for v in tj.experiment_from_config(composed("experiment=demo")).variants)
    with pytest.raises(tj.ConfigError, match="recognition by parts matches a part database"):
        tj.experiment_from_config(composed("experiment=fig20", "experiment.open_set.leave_one_out=true"))


def test_the_open_set_experiment_composes(tmp_path):
    """conf/experiment/open_set.yaml: paper45 beside a folder (pybullet's objects), the folder's
    objects unknown, every catalog object also left out; the folder must be given."""
    for i in range(20):          # the fetched meshes' names (the files are not read here)
        (tmp_path / f"random_{i:03d}.stl").write_text("")
    exp = tj.experiment_from_config(composed("experiment=open_set", f"db.folder={tmp_path}"))
    assert (exp.db, exp.db_folder, exp.profile) == ("paper45", str(tmp_path), "ground")
    assert exp.open_set.unknown_folder and exp.open_set.leave_one_out and len(exp.variants) == 2
    assert set(tj.object_names("paper45")) <= set(exp.objects) and "random_000" in exp.objects
    with pytest.raises(tj.ConfigError, match=r"no db\.folder is given \(add db\.folder="):
        tj.experiment_from_config(composed("experiment=open_set"))
    # an object neither in the subset nor among the folder's files: refused before any loading
    (tmp_path / "random_019.stl").unlink()
    with pytest.raises(tj.ConfigError, match=r"experiment\.objects: 'random_019' is not in the paper45 \+ "):
        tj.experiment_from_config(composed("experiment=open_set", f"db.folder={tmp_path}"))


def test_each_fit_statistic_has_its_calibrated_thresholds():
    """The threshold of an open-set decision without threshold_mm is the profile's calibrated
    one for its statistic (experiments/results/open_set.md): the RMS on both profiles, the
    wrist-corrected RMS underwater; none for p90 and max, or for rms_wrist on the ground. The
    wrist-corrected statistic composes with the grasp ids kept, and its threshold reaches the
    experiment."""
    from tactile_jax.estimation import FIT_STATISTICS
    from tactile_jax.experiment.config import UNKNOWN_FIT_MM, UNKNOWN_FIT_MM_BY_STATISTIC
    assert set(UNKNOWN_FIT_MM_BY_STATISTIC) == set(FIT_STATISTICS)
    for profile, mm in UNKNOWN_FIT_MM.items():
        assert tj.OpenSetConfig().threshold(profile) == mm
    assert tj.OpenSetConfig(statistic="rms_wrist").threshold("underwater") == 2.38
    assert tj.OpenSetConfig(statistic="rms_wrist").threshold("ground") is None
    assert tj.OpenSetConfig(statistic="p90").threshold("ground") is None
    assert tj.OpenSetConfig(statistic="max", threshold_mm=2.5).threshold("ground") == 2.5
    exp = tj.experiment_from_config(composed("sensor=underwater", "experiment.open_set.statistic=rms_wrist",
                                             "+fusion.grasp_ids=true"))
    assert all(v.run.fusion.grasp_ids for v in exp.variants)
    assert exp.open_set.threshold(exp.profile) == 2.38


def test_batch_ransac_case_is_checked():
    with pytest.raises(tj.ConfigError, match=r"estimator\.case: 'e'"):
        tj.experiment_from_config(composed("estimator=batch_ransac", "estimator.case=e"))


def test_true_poses_depend_only_on_seed_object_and_run():
    a = tj.true_poses(0, 3, 5, 0.05)
    b = tj.true_poses(0, 3, 2, 0.05)
    np.testing.assert_array_equal(a[:2], b)
    R = a[:, :3, :3].astype(np.float64)
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape), atol=1e-5)
    assert np.abs(a[:, :3, 3]).max() <= 0.05 and not np.allclose(a[0], tj.true_poses(1, 3, 1, 0.05)[0])


def _tiny_experiment():
    cfg = composed("experiment=demo", "scale=small", *TINY, "experiment.n_runs=3", "experiment.chunk=2",
                   "experiment.objects=[pitcher,sphere]")
    cfg["experiment"]["variants"] = [
        {"label": "BRICPPF", "estimator": {**cfg["estimator"]}},
        {"label": "Batch RANSAC", "estimator": {"name": "batch_ransac",
                                                 "ransac": {"n_triplets": 4, "n_registrations": 32}}}]
    return tj.experiment_from_config(cfg)


def records_table(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def tiny_run(db45, tmp_path_factory):
    """The tiny experiment, stopped after 3 of its 8 chunks, then resumed."""
    exp = _tiny_experiment()
    out = tmp_path_factory.mktemp("tiny")
    tj.run_experiment(exp, out, db=db45, progress=False, max_chunks=3)
    first = {p.name: p.stat().st_mtime_ns for p in (out / "records").glob("*.csv")}
    first_rows = records_table(out / "runs.csv")
    tj.run_experiment(exp, out, db=db45, progress=False)
    return exp, out, first, first_rows


def test_a_stopped_experiment_resumes_without_redoing_runs(tiny_run):
    exp, out, first, first_rows = tiny_run
    assert len(first) == 3
    recs = {p.name: p.stat().st_mtime_ns for p in (out / "records").glob("*.csv")}
    assert len(recs) == 2 * 2 * 2                              # variants × objects × chunks (2 + 1 runs)
    assert all(recs[k] == v for k, v in first.items())         # nothing finished was rewritten
    rows = records_table(out / "runs.csv")
    keys = [(r["variant"], r["object"], r["run"], r["step"]) for r in rows]
    assert len(keys) == len(set(keys)) == 2 * 2 * 3 * exp.n_steps
    old = {(r["variant"], r["object"], r["run"], r["step"]): r for r in first_rows}
    assert all(r == old[k] for k, r in zip(keys, rows) if k in old)
    assert len(list((out / "records").glob("*.npz"))) == 8


def test_outputs_summary_and_figure(tiny_run, db45):
    exp, out, _, _ = tiny_run
    for name in ("experiment.json", "runs.csv", "summary.json", "summary.md", "figure.png", "figure.pdf",
                 "variants.png"):                          # two variants: side by side too
        assert (out / name).stat().st_size > 0, name
    s = json.loads((out / "summary.json").read_text())
    rows = records_table(out / "runs.csv")
    for g in s["groups"]:
        sel = [r for r in rows if r["variant"] == g["variant"] and g["object"] in ("all", r["object"])]
        for step in range(1, exp.n_steps + 1):
            at = [r for r in sel if int(r["step"]) == step]
            k = sum(r["correct"] == "1" for r in at)
            assert g["rate"][step - 1] == pytest.approx(k / len(at))
            ci = stats.binomtest(k, len(at)).proportion_ci(method="wilson")
            assert (g["rate_lo"][step - 1], g["rate_hi"][step - 1]) == pytest.approx((ci.low, ci.high), abs=1e-9)
            errs = [float(r["pose_error_mm"]) for r in at if r["pose_error_mm"]]
            assert g["pose_error_n"][step - 1] == len(errs) == k
            if errs:
                assert g["pose_error_mm"][step - 1] == pytest.approx(np.mean(errs))
                assert max(errs) <= 40.0 + 1e-6                  # capped at 4 cm (§6.1.3)
        reached = [st for st in range(1, exp.n_steps + 1) if g["rate"][st - 1] >= 0.9]
        assert g["steps_to_90"] == (reached[0] if reached else None)
    md = (out / "summary.md").read_text()
    assert "The paper reports" in md and "| BRICPPF | pitcher | 3 |" in md
    # two variants: the steps each needs to reach 0.9, one row per variant, as summary.json has them
    table = md.split("Steps to 0.9 top-1 recognition")[1].split("\n\n")[1].splitlines()
    assert table[0] == "| variant | pitcher | sphere | all |"
    for v, line in zip(("BRICPPF", "Batch RANSAC"), table[2:4]):
        want = [next(g for g in s["groups"] if g["variant"] == v and g["object"] == o)["steps_to_90"]
                for o in ("pitcher", "sphere", "all")]
        assert line == f"| {v} | " + " | ".join("—" if w is None else str(w) for w in want) + " |"
    # the answers are database names or empty (no hypothesis yet)
    assert {r["answer"] for r in rows} <= set(db45.names) | {""}
    # the npz records hold the same answers as the csv
    for p in (out / "records").glob("*.npz"):
        z = np.load(p)
        stem = p.name[:-4]
        with open(out / "records" / f"{stem}.csv", newline="") as f:
            c = list(csv.DictReader(f))
        ans = [db45.names[o] if o >= 0 else "" for o in z["obj"].ravel()]
        assert ans == [r["answer"] for r in c]


def test_recorded_runs_are_finite_and_grow_their_cloud(tiny_run, db45):
    """Both estimators (BRICPPF, Batch RANSAC) with random grasps, end to end: every grasp touched,
    the contact cloud never shrinks and grows over the run, poses are finite, answers are database
    objects or −1, and a hypothesis has a finite score."""
    exp, out, _, _ = tiny_run
    seen = set()
    for p in (out / "records").glob("*.npz"):
        z = np.load(p)
        seen.add(p.name.split("__")[0])
        obj, size = z["obj"], z["cloud_size"]
        assert obj.shape == size.shape == (len(z["runs"]), exp.n_steps)
        assert z["T_world_obj"].shape == obj.shape + (4, 4) and np.isfinite(z["T_world_obj"]).all()
        assert z["contact"].all()
        assert (np.diff(size, axis=1) >= 0).all() and (size[:, -1] > size[:, 0]).all()
        assert ((obj >= -1) & (obj < db45.n_objects)).all()
        assert np.isfinite(z["score"][obj >= 0]).all()
    assert seen == {"BRICPPF", "Batch-RANSAC"}


def test_a_run_with_1cm_sensel_noise_stays_finite(tiny_run, db45, tmp_path):
    """σ_sensel = 1 cm (``sensor.sigma_sensel=0.01``, 50 times the ground profile's) on the mug:
    no NaN or inf anywhere, answers in range; the override is a traced value, so the run uses the
    tiny experiment's BRICPPF program (no new one)."""
    import dataclasses
    exp, *_ = tiny_run
    noisy = dataclasses.replace(exp, sensor=(("sigma_sensel", 0.01),), objects=("mug",),
                                variants=exp.variants[:1], n_runs=2)
    assert noisy.sensor_profile().sigma_sensel == 0.01
    before = tj.run_program_stats()
    out = tj.run_experiment(noisy, tmp_path, db=db45, progress=False, max_chunks=1, plot=False)
    assert tj.run_program_stats()["programs"] == before["programs"]
    (p,) = (out / "records").glob("*.npz")
    z = np.load(p)
    assert np.isfinite(z["T_world_obj"]).all()
    assert not np.isnan(z["score"]).any() and not (z["score"] == np.inf).any()
    assert ((z["obj"] >= -1) & (z["obj"] < db45.n_objects)).all()
    assert np.isfinite(z["pose_error"]).all() and np.isfinite(z["adds"]).all()


def test_objects_left_out_or_unknown_are_never_answered_on_the_same_program(tiny_run, db45, tmp_path):
    """The open-set protocol (issue 25) on the tiny experiment's BRICPPF program: the pitcher's
    run as given and with the pitcher left out of the database, and the mug marked unknown in
    every run. One run per object with chunks of two: a chunk holds both objects' runs. The mark
    is data and the chunk's shape is the tiny one: no new program. A left-out or unknown object is
    never answered; the run with the pitcher present is the tiny experiment's, row for row (a
    run does not depend on the objects beside it); the summary reports each group's fit
    residual and unknown rate."""
    import dataclasses
    exp, out0, *_ = tiny_run
    v = exp.variants[0]
    opened = dataclasses.replace(
        exp, objects=("pitcher", "mug"), n_runs=1, chunk=2,
        variants=(v, tj.Variant(v.label + " · left out", v.run, leave_out=True)),
        open_set=tj.OpenSetConfig(threshold_mm=3.0, unknown=("mug",)))
    before = tj.run_program_stats()
    out = tj.run_experiment(opened, tmp_path, db=db45, progress=False, plot=False)
    assert tj.run_program_stats()["programs"] == before["programs"]
    chunks = sorted(p.name for p in (out / "records").glob("*.csv"))
    # both objects in one chunk; the mug is unknown in every run, so it is not run again left out
    assert chunks == ["BRICPPF---left-out__pitcher__00000-00000.csv", "BRICPPF__pitcher--mug__00000-00000.csv"]
    rows = records_table(out / "runs.csv")
    left = [r for r in rows if r["variant"].endswith("left out")]
    assert left and all(r["object"] == "pitcher" and r["answer"] != "pitcher" for r in left)
    assert all(r["answer"] != "mug" for r in rows)
    old = {r["step"]: r for r in records_table(out0 / "runs.csv")
           if r["variant"] == v.label and r["object"] == "pitcher" and r["run"] == "0"}
    kept = [r for r in rows if r["variant"] == v.label and r["object"] == "pitcher"]
    assert len(kept) == len(old) == opened.n_steps and all(r == old[r["step"]] for r in kept)
    for r in rows:              # the answer's fit: finite with an answer, inf without; RMS, p90 ≤ max
        fit = [float(r[k]) for k in ("fit_mm", "fit_p90_mm", "fit_max_mm")]
        assert (max(fit) < np.inf) == (r["answer"] != ""), r
        assert r["answer"] == "" or max(fit[:2]) <= fit[2], r
        assert r["fit_wrist_mm"] == ""            # the tiny runs' clouds keep no grasp ids
    for p in (out / "records").glob("*.npz"):
        z = np.load(p)
        assert z["known"].shape == (len(z["runs"]), db45.n_objects)
        assert not z["known"][:, db45.index("mug")].any()
        for o, k in zip(z["obj_true"], z["known"]):   # the pitcher: known, except where left out
            if o == db45.index("pitcher"):
                assert k[o] == ("left-out" not in p.name) and k.sum() == db45.n_objects - 1 - ("left-out" in p.name)
    s = json.loads((out / "summary.json").read_text())
    assert s["unknown_threshold_mm"] == 3.0 and s["unknown_statistic"] == "rms"   # the default statistic
    for g in s["groups"]:
        fit = [r for r in rows if r["variant"] == g["variant"] and g["object"] in ("all", r["object"])]
        for step in range(1, opened.n_steps + 1):
            at = [float(r["fit_mm"]) for r in fit if int(r["step"]) == step]
            assert g["unknown_rate"][step - 1] == pytest.approx(np.mean(np.asarray(at) > 3.0))
    assert "Not in the database?" in (out / "summary.md").read_text()


def test_a_recomputed_chunk_is_identical(tiny_run, db45):
    """Same seed, same device: deleting a record and rerunning gives the same rows."""
    exp, out, _, _ = tiny_run
    before = records_table(out / "runs.csv")
    victim = sorted((out / "records").glob("Batch-RANSAC__sphere__*.csv"))[0]
    victim.unlink()
    tj.run_experiment(exp, out, db=db45, progress=False)
    assert records_table(out / "runs.csv") == before


def test_damaged_chunks_are_set_aside_and_computed_again(tiny_run, db45):
    """Issue 22, case 3: one records CSV cut to 200 bytes and another chunk's npz overwritten
    with random bytes. The rerun names both, moves them to records/damaged/ (nothing deleted),
    computes those runs again and writes the same runs.csv as before."""
    exp, out, _, _ = tiny_run
    before = records_table(out / "runs.csv")
    a, b = sorted((out / "records").glob("BRICPPF__*.csv"))[:2]
    a.write_bytes(a.read_bytes()[:200])
    b.with_suffix(".npz").write_bytes(np.random.default_rng(0).bytes(2000))
    with pytest.warns(UserWarning) as said:
        tj.run_experiment(exp, out, db=db45, progress=False, plot=False)
    text = " ".join(str(w.message) for w in said)
    assert a.name in text and b.with_suffix(".npz").name in text and "computed again" in text
    assert records_table(out / "runs.csv") == before
    assert len(list((out / "records" / "damaged").iterdir())) == 4


def test_another_configuration_is_refused_in_the_same_directory(tiny_run, db45):
    exp, out, _, _ = tiny_run
    import dataclasses
    with pytest.raises(tj.ConfigError, match="another configuration"):
        tj.run_experiment(dataclasses.replace(exp, seed=7), out, db=db45, progress=False)


def test_a_sweep_over_values_seeds_and_profiles_compiles_one_run_program(tiny_run, db45, tmp_path):
    """Three λ, both sensor profiles, both seeds and both object orders at the tiny experiment's
    shapes: the real values, the seed's key and the profile are traced arguments, so the whole
    sweep runs on the one program the tiny experiment compiled (none new, none traced again).
    Each setting computes one chunk (``max_chunks=1``) of its first object. Five settings cover
    every value (the full 3 × 2 × 2 product ran the same program 12 times, 90 s of make test):
    the pairs that differ only in the profile, or only in the seed, show that each reaches it."""
    exp, *_ = tiny_run
    import dataclasses
    v = exp.variants[0]
    before = tj.run_program_stats()
    answers = {}
    settings = [(0.01, "ground", 0, 1), (0.01, "underwater", 0, 1), (0.01, "ground", 1, 1),
                (0.02, "underwater", 1, -1), (0.05, "ground", 1, -1)]    # λ, profile, seed, object order
    for lam, profile, seed, order in settings:
        run = dataclasses.replace(v.run, bricppf=dataclasses.replace(v.run.bricppf, lam=lam))
        objects = exp.objects[::order]
        e = dataclasses.replace(exp, variants=(dataclasses.replace(v, run=run),), n_runs=2,
                                profile=profile, seed=seed, objects=objects)
        out = tj.run_experiment(e, tmp_path / f"{lam}_{profile}_{seed}", db=db45, progress=False,
                                max_chunks=1, plot=False)
        rows = tj.read_records(out)
        assert len(rows) == 2 * exp.n_steps and {r["object"] for r in rows} == {objects[0]}
        answers[lam, profile, seed] = [(r["run"], r["step"], r["answer"], r["cloud_size"])
                                       for r in sorted(rows, key=lambda r: (r["run"], r["step"]))]
    after = tj.run_program_stats()
    assert after["programs"] - before["programs"] <= 1          # 0 when tiny_run's program is reused
    # each new program was traced once, or read back traced from the exported-program cache
    assert (after["traces"] + after["loaded"]) - (before["traces"] + before["loaded"]) \
        == after["programs"] - before["programs"]
    # the traced values do reach the program: the profile alone, and the seed alone, change what
    # is sensed (the same object, the pitcher, in each pair)
    assert answers[0.01, "ground", 0] != answers[0.01, "underwater", 0]
    assert answers[0.01, "ground", 0] != answers[0.01, "ground", 1]


def test_eq5_on_surfels_is_read_from_the_config_and_a_negative_radius_refused():
    exp = tj.experiment_from_config(composed("experiment=fig15", "estimator.contact_surfel=true",
                                             "estimator.surfel_radius=0.0015"))
    b, = [v.run.bricppf for v in exp.variants]
    assert b.contact_surfel and b.surfel_radius == 0.0015
    assert not tj.experiment_from_config(composed("experiment=fig15")).variants[0].run.bricppf.contact_surfel
    with pytest.raises(tj.ConfigError, match=r"surfel_radius"):
        tj.experiment_from_config(composed("experiment=fig15", "estimator.surfel_radius=-0.001"))
