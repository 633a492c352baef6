"""A sweep with an invalid job (issue 22, case 8): every job of ``python -m experiments.run -m``
is validated before the first one starts, so the valid jobs before the bad one are not run in
full only for the sweep to stop at it. No compiled program is needed: nothing runs."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _sweep(tmp_path, *overrides):
    sweep = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "experiments.run", "-m", "experiment=demo", "scale=small", *overrides,
           f"hydra.sweep.dir={sweep}"]
    r = subprocess.run(cmd, cwd=ROOT, env={**os.environ, "JAX_PLATFORMS": "cpu"}, capture_output=True,
                       text=True, timeout=300)
    return r, sweep


def test_one_invalid_job_stops_the_sweep_before_any_job(tmp_path):
    # was: the job psi=0.5 ran in full, then psi=1.5 stopped the sweep and sweep.md was never written
    r, sweep = _sweep(tmp_path, "estimator.psi=0.5,1.5", "estimator.lam=0.01,0.05")
    assert r.returncode == 2, r.stderr[-3000:]
    err = r.stderr
    assert "2 job(s) of this sweep cannot run, so none was started" in err, err[-3000:]
    assert "estimator.psi=1.5 estimator.lam=0.01: " in err and "estimator.psi=1.5 estimator.lam=0.05: " in err
    assert "psi" in err.split("estimator.lam=0.05: ")[-1]                 # the message names the field
    assert "estimator.psi=0.5 estimator.lam" not in err                    # the valid jobs are not listed
    assert not sweep.exists() or not any(p.is_dir() for p in sweep.iterdir())   # no job started


def test_an_unknown_key_in_a_sweep_is_named(tmp_path):
    r, sweep = _sweep(tmp_path, "+estimator.n_particle=10,20")
    assert r.returncode == 2, r.stderr[-3000:]
    assert "estimator.n_particle: unknown field" in r.stderr
    assert not sweep.exists() or not any(p.is_dir() for p in sweep.iterdir())
