"""Figs. 19 and 20 (recognition by parts, §5) at ``scale=small``: the 20-object edge database and
its part database are built (24 scan steps per object at this scale), then Fig. 19's command
writes its records, summary, tables and figures; Fig. 20's composition is checked against it."""

import dataclasses
import json

import numpy as np
import pytest

import tactile_jax as tj

from .test_experiment import composed
from .test_experiment_figures import check_paper_table


@pytest.fixture(scope="module")
def edges20(cache_dir):
    return tj.load_database("edges20", out=cache_dir, progress=False)


def test_fig20_composes_as_fig19_does():
    """Fig. 20 is Fig. 19's command on other objects (the same database, part database, sensing,
    exploration and estimator), so the run below of Fig. 19 covers its path; what differs is
    checked here without a run."""
    f19, f20 = (tj.experiment_from_config(composed(f"experiment={f}", "scale=small")) for f in ("fig19", "fig20"))
    assert f20.objects == ("pitcher", "teapot", "martini_glass") and f20.by_parts and f20.db == "edges20"
    assert (f20.profile, f20.parts_scan, f20.variants[0]) == (f19.profile, f19.parts_scan, f19.variants[0])
    # Fig. 20's other variant (whole-object verification) differs from the paper's only in traced
    # values, and so does the verification's free-space term: the program that Fig. 19's run
    # compiles serves them
    assert [v.label for v in f20.variants] == [v.label for v in f19.variants] == ["parts", "parts + verification"]
    rec = [v.run.recognition for v in f20.variants]
    assert ([(r.verify, r.free_lam, r.disagreement_jump, r.object_proposals) for r in rec]
            == [(False, 0.0, False, 8), (True, 0.02, True, 8)])
    # the paper's variant computes the whole-object proposals too (a static count), so that one
    # program serves both
    assert {tj.static_part(v.run) for v in f20.variants + f19.variants} == {tj.static_part(f19.variants[0].run)}


@pytest.mark.slow
def test_parts_figure_at_small_scale(edges20, cache_dir, tmp_path, monkeypatch):
    fig = "fig19"
    # the part database is cached next to the object database, in the session's cache
    monkeypatch.setenv("TACTILE_JAX_CACHE", str(cache_dir))
    # one run of two of its objects: the figure command end to end (the scan of all 20 objects,
    # the runs, every summary table and figure) at a third of the run time of all four (the
    # parts runs are run-bound on 2 cores, about 8 s per run-step)
    exp = tj.experiment_from_config(composed(f"experiment={fig}", "scale=small", "experiment.n_runs=1",
                                             "experiment.objects=[cube_8cm,l_bracket]"))
    # its verification variant, which runs every part of the one program the paper's variant
    # runs too (the paper's answer differs in traced values only: test_fig20_composes_as_fig19_does)
    exp = dataclasses.replace(exp, variants=exp.variants[1:])
    assert exp.variants[0].run.recognition.verify
    assert exp.by_parts and exp.db == "edges20" and exp.parts_scan.n_steps == 24
    tj.run_experiment(exp, tmp_path, db=edges20, progress=False)

    s = json.loads((tmp_path / "summary.json").read_text())
    assert {g["object"] for g in s["groups"]} == set(exp.objects) | {"all"}
    for g in s["groups"]:
        assert len(g["rate"]) == exp.n_steps and all(0.0 <= x <= 1.0 for x in g["rate"])
        assert all(np.isfinite(g["pose_error_mm"]))
        # Fig. 19's quantities: top-5 part recognition and the explored share of a true part
        for k in ("part_rate", "part_rate_lo", "part_rate_hi", "explored", "explored_lo", "explored_hi"):
            assert len(g[k]) == exp.n_steps and all(0.0 <= x <= 1.0 for x in g[k]), (k, g[k])
        assert all(lo <= v <= hi for lo, v, hi in zip(g["explored_lo"], g["explored"], g["explored_hi"]))
    # the part database the runs matched against: every edges20 object was scanned
    pdb = json.loads((tmp_path / "part_database.json").read_text())
    assert set(pdb["parts"]) == set(edges20.names) and sum(pdb["parts"].values()) > 0
    md = (tmp_path / "summary.md").read_text()
    assert "Recognition by parts" in md and "The paper reports" in md
    for name in ("figure.png", "figure.pdf", "parts_figure.png", "parts_figure.pdf", "runs.csv"):
        assert (tmp_path / name).stat().st_size > 0
    rows = (tmp_path / "runs.csv").read_text().splitlines()
    assert len(rows) == 1 + len(exp.objects) * exp.n_runs * exp.n_steps
    assert "part_top5" in rows[0] and "explored" in rows[0]
    check_paper_table(fig, exp, tmp_path)
