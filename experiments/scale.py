"""Issue 25, point 4: recognition and cost against the database's size (45, 200, 1,000 objects).

    python experiments/scale.py --sizes 45,200,1000 --jobs 0                  # paper-sized protocol
    python experiments/scale.py --sizes 45,200 --objects 4 --runs 2 --steps 5  # minutes on a CPU

The databases (the same recognition task in a growing haystack):
  45     paper45;
  200    ``variants100`` (paper45 and 55 procedural variants of other proportions) + pybullet's random
         objects 0-99;
  1000   ``variants500`` (paper45 and 455 variants) + pybullet's random objects 0-499.
(100 and 500: the variants alone.) The random objects are fetched into the cache
(``tactile_jax.objects.fetch_pybullet_objects``); one the loader refuses (``random_168`` has NaN
vertices) is left out and named in the table, so "1000" has 999 objects.

For every size it measures the build (database and true geometry: wall seconds, or "cached";
``--jobs`` CPU processes), the cache file's size, the bytes of the database's and the true
geometry's arrays (what a device holds), then runs BRICPPF (paper parameters, ground profile,
random pad-first grasps; ``--objects`` objects sampled from paper45 with ``--seed``, the same at
every size, ``--runs`` runs each, ``--steps`` steps) and reads recognition at steps 5, 10, 20
and the run-steps per second (compilation excluded) from its summary. Beside it, the feature
pruning of Batch RANSAC alone (stage 3: the 3·N query features of one run-step against the
index, exact ``top_k``, per-object quota as BRICPPF runs it) is timed, to show whether exact
top-W becomes the bottleneck as the index grows.

Writes ``<out>/scale.md``, ``scale.json`` and ``scale.png`` (recognition and throughput against
the size); ``--results FILE`` writes the Markdown there too. Extra arguments are hydra overrides
of the runs (``sensor=underwater``, ``experiment.chunk=64``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import tactile_jax as tj  # noqa: E402
from benchlib import compose_config, publish, timed  # noqa: E402
from tactile_jax.estimation.batch_ransac import (per_object_quota, prune_triplets,  # noqa: E402
                                                 selects_in_blocks)

STEPS_REPORTED = (5, 10, 20)


def database_spec(n: int) -> tuple[str, int]:
    """(catalog subset, random objects) of a database of n objects."""
    if n == 45:
        return "paper45", 0
    fixed = {200: ("variants100", 100), 1000: ("variants500", 500), 100: ("variants100", 0),
             500: ("variants500", 0)}
    if n in fixed:
        return fixed[n]
    raise SystemExit(f"--sizes: {n} objects has no database here; use 45, 100, 200, 500 or 1000")


def nbytes(tree) -> int:
    import jax
    return int(sum(np.asarray(x).nbytes for x in jax.tree.leaves(tree) if hasattr(x, "shape")))


def time_pruning(db, p, repeats: int = 5) -> float:
    """Seconds of stage 3 for one run-step: 3·N query features (drawn from the index itself)
    against the whole index, pruned as the run's Batch RANSAC prunes (``p``: its RansacParams;
    median of ``repeats``)."""
    import jax
    import jax.numpy as jnp
    rng = np.random.default_rng(0)
    q = jnp.asarray(np.asarray(db.feat_matrix)[rng.integers(0, db.feat_matrix.shape[0], 3 * p.n_triplets)])
    q = q.reshape(p.n_triplets, 3, -1)
    # the database is an argument, never a closed-over constant: at 999 objects a constant
    # database made a 2 GiB program that XLA spent minutes folding (2026-12-22, H100)
    # every triplet found: the cloud shortlist's score then reads all 3·N features
    f = jax.jit(lambda d, x: prune_triplets(d, x, jnp.ones(x.shape[0], bool), p))
    return timed(f, db, q, repeats=repeats)


def measure_size(n: int, a, overrides: list[str], objects: list[str]) -> dict:
    import jax
    subset, n_random = database_spec(n)
    folder = None
    if n_random:
        folder = tj.objects.fetch_pybullet_objects(
            tj.objects.default_cache_dir() / "pybullet" / f"random_000-{n_random - 1:03d}", "random", n_random)
    t0 = time.perf_counter()
    # a random object that cannot be used (random_168 has NaN vertices) is left out and reported
    db = tj.load_database(subset, folder=folder, jobs=a.jobs, progress=not a.quiet, skip_bad=True)
    t_db = time.perf_counter() - t0
    info = dict(db.info)
    built = "build_seconds" in info and t_db > 0.5 * float(info["build_seconds"])
    t0 = time.perf_counter()
    world = tj.true_geometry_from_database(db, jobs=a.jobs)
    t_world = time.perf_counter() - t0
    # the stages' times as they end: a time-boxed device call that is cut still tells where it was
    print(f"{db.n_objects} objects: database {t_db:.1f} s, true geometry {t_world:.1f} s", file=sys.stderr, flush=True)
    cache_file = Path(info["cache_file"]) if info.get("cache_file") else None
    row = dict(objects=db.n_objects, subset=subset, random=n_random,
               db_seconds=round(t_db, 1), db_built=built, world_seconds=round(t_world, 1),
               cache_mib=round(cache_file.stat().st_size / 2 ** 20, 1) if cache_file and cache_file.exists() else None,
               db_mib=round(nbytes(db) / 2 ** 20, 1), world_mib=round(nbytes(world) / 2 ** 20, 1),
               feature_rows=int(db.feat_matrix.shape[0]),
               skipped=[f"{Path(p_).name}: {why}" for p_, why in info.get("skipped", ())])
    cfg = compose_config(["experiment=fig17", f"db.objects={subset}"] + ([f"db.folder={folder}", "++db.skip_bad=true"] if folder else [])
                  + [f"experiment.objects=[{','.join(objects)}]", f"experiment.n_runs={a.runs}",
                     f"experiment.n_steps={a.steps}", f"experiment.name=scale{n}",
                     f"experiment.title=BRICPPF with a {db.n_objects}-object database",
                     f"db.jobs={a.jobs}"] + overrides)
    exp = tj.experiment_from_config(cfg)
    est = exp.variants[0].run
    p = est.bricppf.ransac if hasattr(est, "bricppf") else None
    if p is not None:
        row["prune_ms"] = round(1e3 * time_pruning(db, p), 2)
        print(f"{db.n_objects} objects: pruning {row['prune_ms']} ms per run-step", file=sys.stderr, flush=True)
        row["prune_per_object"] = bool(p.prune_per_object)
        shortlist = p.object_shortlist if 0 < p.object_shortlist < db.n_objects else db.n_objects
        row["shortlist"] = shortlist
        row["shortlist_scope"] = p.shortlist_scope if shortlist < db.n_objects else None
        row["quota"] = per_object_quota(p.w_prune, shortlist, db.coarse_mask.shape[1]) \
            if p.prune_per_object else None
        # as prune_per_object decides it (the shortlist path never ranks in blocks)
        row["blocked_selection"] = bool(p.prune_per_object and shortlist == db.n_objects
                                        and selects_in_blocks(db, row["quota"], p.blocked_selection))
    if est.estimator == "bricppf" and est.bricppf.transfer_top:    # the neighbour table, timed apart
        t0 = time.perf_counter()
        db = db.with_neighbours(est.bricppf.transfer_k)
        row["neighbours_seconds"] = round(time.perf_counter() - t0, 1)
        print(f"{db.n_objects} objects: shape neighbours {row['neighbours_seconds']} s", file=sys.stderr, flush=True)
    out = a.out / f"db{n}"
    t0 = time.perf_counter()
    tj.run_experiment(exp, out, db=db, progress=not a.quiet, plot=False)
    row["experiment_seconds"] = round(time.perf_counter() - t0, 1)
    s = json.loads((out / "summary.json").read_text())
    # the pooled group ("all"), or the only one where a single object ran
    g = next((g for g in s["groups"] if g["object"] == "all"), s["groups"][0])
    row["runs"] = g["runs"]
    for k in STEPS_REPORTED:
        if k <= s["n_steps"]:
            row[f"rate_{k}"] = (round(g["rate"][k - 1], 3), round(g["rate_lo"][k - 1], 3), round(g["rate_hi"][k - 1], 3))
            row[f"adds_{k}"] = None if g["adds_mm"][k - 1] is None else round(g["adds_mm"][k - 1], 2)
    sec = g["sec_per_run_step"] or g["sec_per_run_step_incl_compile"]
    row["run_steps_per_s"] = round(1.0 / sec, 2) if sec else None
    row["includes_compile"] = g["sec_per_run_step"] is None
    d = jax.devices()[0]
    stats = d.memory_stats() if hasattr(d, "memory_stats") else None
    row["device_peak_gib"] = round(stats["peak_bytes_in_use"] / 2 ** 30, 2) if stats and "peak_bytes_in_use" in stats else None
    return row


def _quota(r: dict) -> str:
    if not r.get("quota"):
        return ""
    m = r.get("shortlist", r["objects"])
    return (f" ({r['quota']} rows × {m} objects{' shortlisted' if m < r['objects'] else ''}"
            f"{', in blocks' if r.get('blocked_selection') else ''})")


def markdown(rows: list[dict], machine: str, a) -> str:
    extra = getattr(a, "overrides", None)
    lines = [f"### Database size: {a.n_objects} objects × {a.runs} runs × {a.steps} steps, BRICPPF (paper parameters"
             f"{'; ' + ' '.join(f'`{o}`' for o in extra) if extra else ''}), "
             f"ground, random pad-first grasps — {machine}", "",
             "| objects | database | build (s) | true geometry (s) | cache (MiB) | arrays: database / true geometry (MiB) "
             "| feature rows | pruning per run-step (ms) | run-steps/s | device peak (GiB) | "
             + " | ".join(f"top-1 at step {k}" for k in STEPS_REPORTED) + " |",
             "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|" + "---:|" * len(STEPS_REPORTED)]
    for r in rows:
        name = r["subset"] + (f" + {r['random']} random" if r["random"] else "")
        rates = []
        for k in STEPS_REPORTED:
            v = r.get(f"rate_{k}")
            rates.append("—" if v is None else f"{v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}]")
        lines.append(
            f"| {r['objects']} | {name} | {r['db_seconds'] if r['db_built'] else 'cached'} | {r['world_seconds']} "
            f"| {r['cache_mib']} | {r['db_mib']} / {r['world_mib']} | {r['feature_rows']} "
            f"| {r.get('prune_ms', '—')}{_quota(r)} "
            f"| {r['run_steps_per_s']}{' (incl. compile)' if r['includes_compile'] else ''} "
            f"| {r['device_peak_gib'] if r['device_peak_gib'] is not None else '—'} | " + " | ".join(rates) + " |")
    skipped = sorted({s_ for r in rows for s_ in r.get("skipped", [])})
    lines += ([""] + [f"Left out of the folder (the loader refuses them): {', '.join(skipped)}."] if skipped else [])
    lines += ["", "Build: wall seconds of this call (with `--jobs` CPU processes), or *cached* when the cache held it. "
              "True geometry: wall seconds, from its cache when it had it. Pruning: stage 3 of Batch RANSAC "
              "alone for one run-step (3·N query features against the whole index; with BRICPPF's per-object "
              "quota, the k nearest rows of each object, or of each of the M objects an object shortlist keeps; "
              "*in blocks* where the runs rank each object's rows in blocks of real rows, "
              "`ransac.blocked_selection`). Top-1 [95 % Wilson interval] over "
              f"{a.n_objects} paper45 objects sampled with seed {a.seed}, the same at every size."]
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    x = [r["objects"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    for k, m in zip(STEPS_REPORTED, "os^"):
        pts = [(xi, r[f"rate_{k}"]) for xi, r in zip(x, rows) if r.get(f"rate_{k}")]
        if pts:
            xs, v = zip(*pts)
            v = np.array(v)
            ax[0].errorbar(xs, v[:, 0], yerr=[v[:, 0] - v[:, 1], v[:, 2] - v[:, 0]], marker=m, capsize=3,
                           label=f"step {k}")
    ax[0].set(xscale="log", xlabel="objects in the database", ylabel="recognition rate (top-1)", ylim=(0, 1.05),
              title="Recognition")
    ax[0].legend()
    ax[1].plot(x, [r["run_steps_per_s"] for r in rows], "o-", label="whole run-step")
    ax[1].set(xscale="log", yscale="log", xlabel="objects in the database", ylabel="run-steps / s",
              title="Throughput")
    if any(r.get("prune_ms") for r in rows):
        ax2 = ax[1].twinx()
        ax2.plot(x, [r.get("prune_ms") for r in rows], "s--", color="C3", label="feature pruning")
        ax2.set_ylabel("feature pruning per run-step (ms)", color="C3")
    for a_ in ax:
        a_.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes", default="45,200,1000")
    p.add_argument("--objects", type=int, default=20, dest="n_objects", help="paper45 objects explored (sampled)")
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--seed", type=int, default=0, help="which paper45 objects are sampled")
    p.add_argument("--jobs", type=int, default=0, help="CPU processes of the builds (0: one per CPU)")
    p.add_argument("--out", type=Path, default=ROOT / "outputs" / "scale")
    p.add_argument("--results", type=Path, default=None)
    p.add_argument("-q", "--quiet", action="store_true")
    a, overrides = p.parse_known_args(argv)
    a.overrides = overrides          # named in the table's title (and in each row of scale.json)
    try:
        sizes = [int(s) for s in a.sizes.split(",")]
    except ValueError:
        raise SystemExit(f"--sizes: a comma-separated list of object counts, got {a.sizes!r}") from None
    for s in sizes:
        database_spec(s)
    if not 1 <= a.n_objects <= 45 or a.runs < 1 or a.steps < 1 or a.jobs < 0:
        raise SystemExit("--objects must be 1..45, --runs and --steps ≥ 1, --jobs ≥ 0")
    names = tj.objects.object_names("paper45")
    objects = [names[i] for i in sorted(np.random.default_rng(a.seed).choice(45, a.n_objects, replace=False))]
    a.out.mkdir(parents=True, exist_ok=True)
    import jax
    d = jax.devices()[0]
    machine = f"{d.platform}: {getattr(d, 'device_kind', d.platform)}, {os.cpu_count()} CPU cores, jax {jax.__version__}"
    rows = []
    done = a.out / "scale.json"
    if done.exists():        # sizes measured by an earlier call (a time-boxed device call) are kept
        rows = [r for r in json.loads(done.read_text())["rows"] if r["objects"] not in sizes]
    for n in sizes:
        row = dict(measure_size(n, a, overrides, objects), overrides=overrides)
        rows = sorted(rows + [row], key=lambda r: r["objects"])
        tj.files.write_json_atomic(done, dict(machine=machine, objects=objects, rows=rows))
        print(json.dumps(row), flush=True)
    md = markdown(rows, machine, a)
    (a.out / "scale.md").write_text(md)
    figure(rows, a.out / "scale.png")
    publish(md, a.results)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
