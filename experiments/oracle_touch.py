"""Issue 26: how far can the choice of one grasp move top-1? A bound with hindsight.

    python experiments/oracle_touch.py [--step 2] [--candidates 16] [--estimator-keys 4] [--out FILE.json]
                                       [overrides ...]

The runs of ``experiment=active`` (paper45, today's BRICPPF, the random strategy's pad-first
grasps, the experiment's keys and true poses; hydra overrides such as ``experiment.n_runs=8``
or ``sensor=underwater free_space=certified`` apply). Steps 1 to S − 1 are each run's own. At
step S (``--step``) the run tries C (``--candidates``) grasps: its own (candidate 0, the random
strategy's grasp) and C − 1 other random pad-first grasps (other keys, planned on the object on
the table as the random strategy's are), each measured, fused and given to the filter step with
E (``--estimator-keys``) estimator keys: the run's own of step S, and E − 1 others.

Per run and candidate the share of the E keys whose answer is the true object estimates p_c,
how likely that grasp makes the step right. The best grasp's p* = max_c p_c is what a rule that
chose step S's grasp among C such grasps knowing the truth would reach, and so bounds any rule
that does not know it. Two estimates bracket it: *best grasp*, the largest of the C shares
(biased upward: the largest of C noisy shares), and *chosen on other keys*, the grasp of the
largest share over keys 2..E scored on the run's own key (unbiased for a grasp chosen by a
noisy estimate, so at most p* in expectation; needs E ≥ 2). *Any* is the share of runs where
some candidate and key is right: with the estimator's luck chosen too, a loose bound.

Issue 26 asks next-best touch to reach 0.9 in half of random's steps: on Fig. 17's protocol
random needs 4, so step 2. Also reported: the filter's weight on the true object after the
step, and the contacts in the cloud. Prints a table; ``--out`` writes the numbers as JSON, with
each run's (C, E) right answers.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import tactile_jax as tj  # noqa: E402
from benchlib import compose_config  # noqa: E402
from tactile_jax.estimation import get_estimator  # noqa: E402
from tactile_jax.files import write_json_atomic  # noqa: E402
from tactile_jax.runs import observe  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--step", type=int, default=2, help="the step whose grasp is chosen with hindsight (S ≥ 1)")
    ap.add_argument("--candidates", type=int, default=16, help="grasps tried at step S, the run's own included")
    ap.add_argument("--estimator-keys", type=int, default=4, help="filter keys per candidate, the run's own first")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("overrides", nargs="*", help="hydra overrides of experiment=active")
    a = ap.parse_args()
    if a.step < 1 or a.candidates < 1 or a.estimator_keys < 1:
        raise SystemExit("--step, --candidates and --estimator-keys must be at least 1")
    exp = tj.experiment_from_config(compose_config(["experiment=active", *a.overrides]))
    runs = [v for v in exp.variants if v.run.strategy == "random"]
    if not runs:
        raise SystemExit("oracle_touch: the experiment has no variant with the random strategy")
    cfg = runs[0].run
    if a.step > cfg.n_steps:
        raise SystemExit(f"--step {a.step}: the experiment has {cfg.n_steps} steps")
    t_start = time.perf_counter()
    db = tj.load_experiment_database(exp, progress=False)
    world = tj.true_geometry_from_database(db)
    # stage lines: a device call cut by its limit still says how far it came
    print(f"oracle_touch: database and true geometry ready in {time.perf_counter() - t_start:.0f} s; "
          f"{len(exp.objects)} objects x {exp.n_runs} runs, step {a.step}, {a.candidates} grasps x "
          f"{a.estimator_keys} keys (the first object includes the compile)", flush=True)
    g = tj.Gripper()
    prof = exp.sensor_profile()
    dirs = tj.cone_directions()
    est, p, S, C, E = get_estimator(cfg.estimator), cfg.bricppf, a.step, a.candidates, a.estimator_keys

    def one_run(key, obj, T_true):
        keys = jax.random.split(key, cfg.n_steps)      # the run's keys, as simulate_run splits them

        def body(carry, k):
            fused, state = carry
            fused, obs, _, k_e = observe(k, fused, world, g, prof, obj, T_true, cfg, dirs)
            state, _ = est.step(k_e, state, obs, db, p)
            return (fused, state), None

        carry = (tj.init_fused(T_true[:3, 3], cfg.fusion), est.init(jax.random.fold_in(key, cfg.n_steps), db, p))
        (fused, state), _ = jax.lax.scan(body, carry, keys[:S - 1])
        k_step = keys[S - 1]
        k_est = jax.random.split(k_step)[1]            # the run's estimator key of step S

        def try_grasp(k_grasp):
            f2, obs, _, _ = observe(k_grasp, fused, world, g, prof, obj, T_true, cfg, dirs)

            def filter_step(k):
                st, info = est.step(k, state, obs, db, p)
                return info.obj, jnp.sum(jnp.where(st.obj == obj, jnp.exp(st.log_w), 0.0))
            own_k = filter_step(k_est)
            other_k = jax.lax.map(lambda e: filter_step(jax.random.fold_in(k_est, e)), jnp.arange(1, E))
            ans, mass = jax.tree.map(lambda x, y: jnp.concatenate([x[None], y]), own_k, other_k)
            return ans, mass, f2.cloud.mask.sum()

        own = try_grasp(k_step)
        others = jax.vmap(lambda c: try_grasp(jax.random.fold_in(k_step, c)))(jnp.arange(1, C))
        return jax.tree.map(lambda x, y: jnp.concatenate([x[None], y]), own, others)

    f = jax.jit(lambda ks, objs, Ts: jax.lax.map(lambda x: one_run(*x), (ks, objs, Ts)))
    base = jax.random.key(exp.seed)
    rows, t0 = {}, time.perf_counter()
    for name in exp.objects:
        o = db.index(name)
        ks = jax.vmap(lambda r: jax.random.fold_in(jax.random.fold_in(base, o), r))(jnp.arange(exp.n_runs))
        Ts = jnp.asarray(tj.true_poses(exp.seed, o, exp.n_runs, exp.pose_offset))
        ans, mass, size = (np.asarray(x) for x in f(ks, jnp.full(exp.n_runs, o, jnp.int32), Ts))
        right = ans == o                                                       # (runs, C, E)
        share = right.mean(2)                                                  # (runs, C)
        # the grasp chosen on keys 2..E, scored on key 1 (the run's own): unbiased by the choice
        pick = np.argmax(right[:, :, 1:].mean(2), 1) if E > 1 else np.zeros(exp.n_runs, int)
        chosen = right[np.arange(exp.n_runs), pick, 0]
        rows[name] = dict(runs=exp.n_runs, own=float(right[:, 0, 0].mean()), own_grasp=float(share[:, 0].mean()),
                          best_grasp=float(share.max(1).mean()), chosen_on_other_keys=float(chosen.mean()),
                          any=float(right.any((1, 2)).mean()),
                          per_candidate=float(share.mean()), truth_weight_own=float(mass[:, 0, 0].mean()),
                          truth_weight_best=float(mass.mean(2).max(1).mean()), contacts_own=float(size[:, 0].mean()),
                          contacts_mean=float(size.mean()))
        print(f"{name} ({time.perf_counter() - t0:.0f} s): {rows[name]}", flush=True)
        rows[name]["right"] = right.astype(int).tolist()
        if a.out:                  # what has finished, after every object (a cut run keeps it)
            write_json_atomic(a.out, dict(step=S, candidates=C, estimator_keys=E, profile=exp.profile,
                                          overrides=a.overrides, objects=rows, partial=True))
    n = sum(r["runs"] for r in rows.values())
    allr = {k: sum(r[k] * r["runs"] for r in rows.values()) / n for k in next(iter(rows.values()))
            if k not in ("runs", "right")}
    out = dict(step=S, candidates=C, estimator_keys=E, profile=exp.profile, overrides=a.overrides, objects=rows,
               all=dict(runs=n, **allr),
               seconds=round(time.perf_counter() - t0, 1),
               machine=f"{jax.default_backend()}: {jax.devices()[0].device_kind}, jax {jax.__version__}")
    print(f"\n| object | runs | top-1 at step {S}: the run itself | its grasp over {E} keys | mean grasp of {C} | "
          f"best grasp of {C} (hindsight) | best grasp chosen on other keys | any grasp and key | "
          f"truth's weight, own / best grasp | contacts, own / mean |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, r in [*rows.items(), ("all", out["all"])]:
        print(f"| {name} | {r['runs']} | {r['own']:.2f} | {r['own_grasp']:.2f} | {r['per_candidate']:.2f} | "
              f"{r['best_grasp']:.2f} | {r['chosen_on_other_keys']:.2f} | {r['any']:.2f} | "
              f"{r['truth_weight_own']:.2f} / {r['truth_weight_best']:.2f} | "
              f"{r['contacts_own']:.0f} / {r['contacts_mean']:.0f} |")
    if a.out:
        write_json_atomic(a.out, out)


if __name__ == "__main__":
    main()
