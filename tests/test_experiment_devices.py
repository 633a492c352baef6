"""Experiments across processes: a hydra sweep killed and resumed (1 vs 4 devices: test_experiment_shard.py)."""

import os
import signal
import subprocess
import sys
import time

from .test_experiment import ROOT, TINY


def test_a_killed_sweep_resumes_and_writes_one_table(db45, cache_dir, tmp_path):
    """``-m estimator.lam=0.01,0.05`` through the hydra CLI with the basic launcher: killed once the
    first chunk of the first job is on disk, then rerun: nothing finished is redone, and the run
    log shows the second job reusing the first job's run program (λ is traced, not static)."""
    sweep = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "experiments.run", "-m", "experiment=demo", "scale=small", *TINY,
           "experiment.objects=[sphere]", "experiment.n_runs=4", "experiment.chunk=2",
           "estimator.lam=0.01,0.05", f"hydra.sweep.dir={sweep}"]
    env = {**os.environ, "TACTILE_JAX_CACHE": str(cache_dir), "JAX_PLATFORMS": "cpu"}
    p = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         start_new_session=True)
    t0 = time.time()
    while not list(sweep.glob("*/records/*.csv")):
        assert p.poll() is None, p.stderr.read().decode()[-3000:]
        assert time.time() - t0 < 1500, "no record written"
        time.sleep(1)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    first = {q: q.stat().st_mtime_ns for q in sweep.glob("*/records/*.csv")}
    assert len(first) == 1
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    recs = list(sweep.glob("*/records/*.csv"))
    assert len(recs) == 2 * 2                                  # 2 jobs × 2 chunks of 2 runs
    assert all(q.stat().st_mtime_ns == t for q, t in first.items())
    assert len([d for d in sweep.iterdir() if d.is_dir()]) == 2
    table = (sweep / "sweep.md").read_text()
    assert "estimator.lam=0.01" in table and "estimator.lam=0.05" in table
    # the rerun finished job 0 (one chunk left) and ran job 1 in one process: one program for both
    jobs = sorted((d for d in sweep.iterdir() if d.is_dir()), key=lambda d: "lam=0.05" in d.name)
    logs = [(d / "run.log").read_text() for d in jobs]
    assert "run programs: 1 new in this job, 1 in this process" in logs[0], logs[0]
    assert "run programs: 0 new in this job, 1 in this process" in logs[1], logs[1]
