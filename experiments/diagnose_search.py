"""Where BRICPPF's search loses the truth (issue 23, point 3): per step, whether Batch RANSAC
proposed the truth at all, how it ranked, and whether a particle near it survived resampling.

    python experiments/diagnose_search.py experiment=fig15 scale=medium free_space=certified \
        [--runs 5] [--steps 10] [--tol 0.005] [--out FILE]

Runs the experiment's first variant with the same keys, true poses and sensing as
``experiments.run`` (``tactile_jax.runs.observe``, the run's own step), and at every step keeps,
from ``tactile_jax.estimation.diagnosis``: the number of Batch RANSAC hypotheses near the truth
(``near_truth``: the true object, its surface within ``--tol`` of the true surface, ADD-S-like),
their best rank by the weight the filter draws them with (eq. 6) and by the particle weight
(eq. 6 × eq. 10), and the particles near the truth after resampling. A wrong answer is then

* **proposal**: no hypothesis and no particle near the truth (Batch RANSAC never registered it);
* **drawing**: a hypothesis near the truth, but no particle kept it;
* **answer**: a particle near the truth, but another one scored higher (the model's choice).

Prints a table per step (shares over the runs) and appends it to ``--out``, then the recall of
Batch RANSAC's feature pruning for the same triplets (``triplet_recall``): whether each triplet
point's true correspondence survives the top-W, and its rank by feature distance.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import tactile_jax as tj
from benchlib import emit_table
from tactile_jax.estimation.batch_ransac import per_object_quota
from tactile_jax.estimation.bricppf import step_keys, step_with_hypotheses
from tactile_jax.estimation.diagnosis import near_truth, proposal_ranks, triplet_recall
from tactile_jax.estimation.registry import get_estimator
from tactile_jax.experiment.config import fit_exploration_radius

CONF = Path(__file__).resolve().parent.parent / "conf"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("overrides", nargs="*", default=["experiment=fig15", "scale=medium", "free_space=certified"])
    ap.add_argument("--runs", type=int, default=None, help="runs per object (default: the experiment's)")
    ap.add_argument("--steps", type=int, default=None, help="steps (default: the experiment's)")
    ap.add_argument("--tol", type=float, default=0.005, help="near the truth: ADD-S-like error below this (m)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = OmegaConf.to_container(compose("config", overrides=a.overrides), resolve=True)
    exp = tj.experiment_from_config(cfg)
    if exp.by_parts or exp.variants[0].run.estimator != "bricppf":
        raise SystemExit(f"{' '.join(a.overrides)}: diagnoses BRICPPF runs only")
    db = tj.load_experiment_database(exp)
    world = tj.true_geometry_from_database(db)
    gripper = tj.Gripper(tj.PAD_324 if exp.pads == 324 else tj.sensing.PAD_72)
    profile = exp.sensor_profile()
    run_cfgs, _ = fit_exploration_radius(db, [exp.variants[0].run], exp.parts_scan)
    rc = run_cfgs[0]
    n_runs = a.runs or exp.n_runs
    n_steps = a.steps or rc.n_steps
    rc = dataclasses.replace(rc, n_steps=n_steps)
    p = rc.bricppf
    est = get_estimator("bricppf")
    dirs = tj.cone_directions()
    base = jax.random.key(exp.seed)

    def one(obj, run, T_true):
        key = jax.random.fold_in(jax.random.fold_in(base, obj), run)     # as experiments.run

        def body(carry, k):
            fused, state = carry
            fused, obs, _, k_e = tj.runs.observe(k, fused, world, gripper, profile, obj, T_true, rc, dirs)
            state, info, h = step_with_hypotheses(k_e, state, obs, db, p)
            n_near, r_c, r_f = proposal_ranks(jax.random.fold_in(k_e, 2), db, obs, p, h, obj, T_true, a.tol)
            kept = (near_truth(db, state.obj, state.T_world_obj, obj, T_true, a.tol) & jnp.isfinite(state.score)).sum()
            ans_near = near_truth(db, info.obj[None], info.T_world_obj[None], obj, T_true, a.tol)[0]
            # the step's own Batch RANSAC key: the very triplets it drew
            rec = triplet_recall(step_keys(k_e).ransac, db, obs.contacts, obs.contact_mask, p.ransac, obj, T_true, a.tol)
            return (fused, state), (info.obj, ans_near, n_near, r_c, r_f, kept, rec)

        carry = (tj.init_fused(T_true[:3, 3], rc.fusion), est.init(jax.random.fold_in(key, n_steps), db, p))
        return jax.lax.scan(body, carry, jax.random.split(key, n_steps))[1]

    f = jax.jit(lambda o, r, T: jax.lax.map(lambda a: one(*a), (o, r, T)))   # a run at a time: memory
    outs = []
    for name in exp.objects:
        o = db.index(name)
        T = tj.true_poses(exp.seed, o, exp.n_runs, exp.pose_offset)[:n_runs]
        r = jax.tree.map(np.asarray, f(jnp.full(n_runs, o, jnp.int32), jnp.arange(n_runs, dtype=jnp.int32),
                                       jnp.asarray(T)))
        outs.append((name, o, r))
        print(f"{name}: done", flush=True)
    rows, rec_rows = [], []
    for s in range(n_steps):
        found, n_true, kept_w, rank = (np.concatenate([r[-1][i][:, s] for _, _, r in outs]) for i in range(4))
        ok = found[:, :, None] & (n_true > 0)                              # (runs, N, 3) a true row exists
        pts = ok.sum()
        rec_rows.append([str(s + 1), f"{found.mean():.2f}", f"{pts / max(found.sum() * 3, 1):.2f}",
                         f"{np.median(rank[ok]):.0f}" if pts else "—",
                         f"{(kept_w[ok] > 0).mean():.2f}" if pts else "—",
                         f"{np.mean(np.all(kept_w > 0, axis=2) & found):.3f}",
                         f"{np.mean(np.all(kept_w > 0, axis=2)[found]) if found.any() else 0:.3f}"])
    for s in range(n_steps):
        cols = {k: [] for k in ("right", "near_h", "rc", "rf", "kept", "proposal", "drawing", "answer")}
        for name, o, (obj, ans_near, n_near, r_c, r_f, kept, _) in outs:
            right = (obj[:, s] == o) & ans_near[:, s]
            cols["right"] += list(right)
            cols["near_h"] += list(n_near[:, s] > 0)
            cols["rc"] += [x for x in r_c[:, s] if x >= 0]
            cols["rf"] += [x for x in r_f[:, s] if x >= 0]
            cols["kept"] += list(kept[:, s] > 0)
            wrong = ~right
            cols["proposal"] += list(wrong & (n_near[:, s] == 0) & (kept[:, s] == 0))
            cols["drawing"] += list(wrong & (n_near[:, s] > 0) & (kept[:, s] == 0))
            cols["answer"] += list(wrong & (kept[:, s] > 0))
        m = lambda k: f"{np.mean(cols[k]):.2f}"
        med = lambda k: f"{np.median(cols[k]):.0f}" if cols[k] else "—"
        rows.append([str(s + 1), m("right"), m("near_h"), med("rc"), med("rf"), m("kept"),
                     m("proposal"), m("drawing"), m("answer")])
    emit_table(f"Search diagnosis of `{' '.join(a.overrides)}` ({n_runs} runs per object, {', '.join(exp.objects)}; "
               f"near the truth: ≤ {a.tol * 1000:.0f} mm)",
               ["step", "right (object and pose)", "a hypothesis near the truth", "its rank by eq. 6 (median)",
                "by eq. 6 × eq. 10", "a particle near the truth", "wrong: proposal", "wrong: drawing",
                "wrong: answer"], rows, a.out)
    W = min(p.ransac.w_prune, db.feat_matrix.shape[0])
    O, Nc = db.coarse_mask.shape
    kept_what = (f"the {per_object_quota(W, O, Nc)} nearest rows of each of {O} objects" if p.ransac.prune_per_object
                 else f"W = {W} of {db.feat_matrix.shape[0]} index rows")
    emit_table(f"Feature pruning of the same runs' triplets (N = {p.ransac.n_triplets} per step, {kept_what}; "
               f"a point's true row: the true object's coarse point within "
               f"{a.tol * 1000:.0f} mm of its correspondence)",
               ["step", "triplets found", "points with a true row", "rank of the best true row (median)",
                "points whose true row is kept", "triplets with all three kept (of all)", "(of those found)"],
               rec_rows, a.out)


if __name__ == "__main__":
    main()
