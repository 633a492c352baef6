"""Compile time of the whole-run program, first process against second (the persistent cache), and
one program for a sweep (traced parameters).

    python experiments/bench_compile.py [--setting tiny|paper] [--db paper45] [--out results.md]

Starts this script twice as a child process with one fresh compilation cache folder
(``TACTILE_JAX_COMPILE_CACHE``). Each child runs the experiment runner on one chunk of runs and
times its first call (trace + compile, or trace + read from the cache, + run) and a second call at
the same shapes with other real values (λ, the underwater profile, another seed: run only), and
reports ``tj.run_program_stats()``. The first process compiles; the second should spend a small
fraction of that. Database and true geometry come from the cache folder (built first if missing).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SETTINGS = {
    # the test suite's tiny estimator (tests/test_experiment.py TINY)
    "tiny": dict(n_particles=8, ransac=dict(n_triplets=4, n_registrations=32), eval_contacts=128, icp_iter=4),
    "paper": {},
}


def child(setting: str, db_name: str, steps: int, chunk: int) -> dict:
    import jax
    import tactile_jax as tj
    cfg = {"db": {"objects": db_name}, "sensor": {"profile": "ground", "pads": 72},
           "exploration": {"strategy": "random", "tries": 3}, "seed": 0,
           "estimator": {"name": "bricppf", **SETTINGS[setting]},
           "experiment": {"name": "bench_compile", "objects": ["pitcher"], "n_runs": chunk,
                          "n_steps": steps, "chunk": chunk}}
    exp = tj.experiment_from_config(cfg)
    t = time.perf_counter()
    db = tj.load_experiment_database(exp, progress=False)
    tj.true_geometry_from_database(db)
    t_data = time.perf_counter() - t
    out = {}
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        tj.run_experiment(exp, Path(d) / "a", db=db, progress=False)
        out["first_s"] = time.perf_counter() - t
        v = exp.variants[0]
        other = dataclasses.replace(exp, profile="underwater", seed=1, variants=(dataclasses.replace(
            v, run=dataclasses.replace(v.run, bricppf=dataclasses.replace(v.run.bricppf, lam=0.05))),))
        t = time.perf_counter()
        tj.run_experiment(other, Path(d) / "b", db=db, progress=False)
        out["second_s"] = time.perf_counter() - t
    out.update(tj.run_program_stats(), data_s=t_data, device=str(jax.devices()[0].device_kind),
               platform=jax.devices()[0].platform)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--setting", choices=sorted(SETTINGS), default="tiny")
    ap.add_argument("--db", default="paper45")
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--chunk", type=int, default=2)
    ap.add_argument("--out", default=None)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print("RESULT " + json.dumps(child(a.setting, a.db, a.steps, a.chunk)))
        return
    with tempfile.TemporaryDirectory() as xla:
        env = {**os.environ, "TACTILE_JAX_COMPILE_CACHE": xla}
        env.pop("JAX_COMPILATION_CACHE_DIR", None)
        res = []
        for i in (1, 2):
            t = time.perf_counter()
            p = subprocess.run([sys.executable, __file__, "--child", "--setting", a.setting, "--db", a.db,
                                "--steps", str(a.steps), "--chunk", str(a.chunk)],
                               env=env, capture_output=True, text=True, check=False)
            if p.returncode:
                sys.exit(p.stderr[-3000:])
            r = json.loads([ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")][-1][7:])
            r["process_s"] = time.perf_counter() - t
            res.append(r)
    sys.path.insert(0, os.path.dirname(__file__))
    from benchlib import emit_table
    rows = []
    for i, r in enumerate(res, 1):
        comp = r["first_s"] - r["second_s"]
        rows.append([f"process {i}", f"{r['first_s']:.1f}", f"{r['second_s']:.1f}", f"{comp:.1f}",
                     f"{r['programs']} / {r['traces']} / {r['loaded']}", f"{r['process_s']:.1f}"])
    ratio = (res[1]["first_s"] - res[1]["second_s"]) / max(res[0]["first_s"] - res[0]["second_s"], 1e-9)
    rows.append(["second / first compile", "", "", f"{100 * ratio:.0f} %", "", ""])
    emit_table(f"Run program, first and second process ({a.setting} estimator, {a.db}, BRICPPF, chunk of "
               f"{a.chunk} runs × {a.steps} steps)",
               ["", "first call (s)", "second call (s): other λ, profile, seed", "compile ≈ first − second (s)",
                "programs / traced / read back traced", "process wall (s)"], rows, a.out)


if __name__ == "__main__":
    main()
