"""Every paper figure command at ``scale=small`` (Figs. 14-18 in process, Fig. A1 through the CLI;
Fig. 13, the longest, in test_experiment_fig13.py so that the two pytest workers share the load)."""

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import tactile_jax as tj

from .test_experiment import ROOT, composed

@pytest.mark.slow          # a figure command, like Figs. 13-20 below: make test-slow
def test_fig_a1_through_the_cli(cache_dir, tmp_path):
    """``experiment=figA1`` computes the 19-shape heat maps (no runs) and writes its outputs."""
    env = {**os.environ, "TACTILE_JAX_CACHE": str(cache_dir), "JAX_PLATFORMS": "cpu"}
    r = subprocess.run([sys.executable, "-m", "experiments.run", "experiment=figA1", f"hydra.run.dir={tmp_path}"],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads((tmp_path / "summary.json").read_text())
    assert len(s["labels"]) == 19 and set(s["distances"]) == {"Spin Image", "PFH", "FPFH"}
    for d in s["distances"].values():
        d = np.asarray(d)
        assert d.shape == (19, 19) and np.isfinite(d).all()
        np.testing.assert_allclose(d, d.T, atol=1e-9)
        assert np.allclose(np.diag(d), 0)
        # two planar faces look alike to every descriptor; a face and an edge do not
        face5, face10, edge5 = (s["labels"].index(x) for x in ("cube 5 face", "cube 10 face", "cube 5 edge"))
        assert d[face5, face10] < 0.25 * d[face5, edge5]
    for name in ("figure.png", "figure.pdf", "summary.md"):
        assert (tmp_path / name).stat().st_size > 0


@pytest.mark.slow
@pytest.mark.parametrize("fig", ["fig14", "fig15", "fig16", "fig17", "fig18"])
def test_figure_commands_at_small_scale(fig, db45, cache_dir, tmp_path):
    """Each paper figure at ``scale=small`` writes its records, summary and figure."""
    check_figure_at_small_scale(fig, db45, cache_dir, tmp_path)


def check_paper_table(fig, exp, out):
    """experiments/paper_table.py reads the figure's outputs: one row per compared quantity and
    matching variant, at the paper's step, or at our last one when our runs are shorter."""
    from experiments import paper_table
    rows = paper_table.rows_for(out)
    points = paper_table.PAPER[fig]
    assert len(rows) == sum(sum(sub in v.label for v in exp.variants) for sub, *_ in points) > 0
    steps = [min(step, exp.n_steps) for sub, _, step, *_ in points for v in exp.variants if sub in v.label]
    assert [int(r[4].split()[0]) for r in rows] == steps
    assert all(r[0] == fig and f"{exp.n_runs} runs × {exp.n_steps} steps" in r[2] for r in rows)


#: The figure tests run one run per object in chunks of one: the command end to end, every variant
#: and object, at half the small scale's run time (Batch RANSAC's case d, 100,000 samples, runs
#: about 35 s per run on two cores). All of them use it, so they still share programs: Figs. 15
#: and 17 reuse Fig. 14's BRICPPF program, Fig. 18 Fig. 16's, Fig. 13's case d Fig. 14's.
ONE_RUN = ("experiment.n_runs=1", "experiment.chunk=1")
#: and with the paper's free space, which the underwater figures (fig15, fig16) replace by
#: free_space=certified in their files: so they keep sharing the programs above (the certified
#: choice is checked in tests/test_experiment.py, its kernels in tests/sensing and estimation)
PAPER_FREE = ("free_space=paper",)


def check_figure_at_small_scale(fig, db45, cache_dir, tmp_path, select=None):
    """``select``: the labels of the variants to run (all when None)."""
    exp = tj.experiment_from_config(composed(f"experiment={fig}", "scale=small", *ONE_RUN, *PAPER_FREE))
    if select is not None:
        exp = dataclasses.replace(exp, variants=tuple(v for v in exp.variants if v.label in select))
    db = db45 if exp.db == "paper45" else tj.load_database(exp.db, out=cache_dir, progress=False)
    tj.run_experiment(exp, tmp_path, db=db, progress=False)
    s = json.loads((tmp_path / "summary.json").read_text())
    want = {(v.label, o) for v in exp.variants for o in exp.objects}
    assert {(g["variant"], g["object"]) for g in s["groups"] if g["object"] != "all"} == want
    for g in s["groups"]:
        assert len(g["rate"]) == exp.n_steps and all(0.0 <= x <= 1.0 for x in g["rate"])
        assert all(np.isfinite(g["pose_error_mm"]))
    for name in ("summary.md", "figure.png", "figure.pdf", "runs.csv"):
        assert (tmp_path / name).stat().st_size > 0
    check_paper_table(fig, exp, tmp_path)
