"""Issue 26: do next-best touch's predicted contacts track what its candidates touch on the table?

    python experiments/diagnose_info_gain.py [OBJECT] [--out FILE.json]

On paper45 (ground profile), the object OBJECT (pitcher) at the identity pose, and beliefs of
eight distinct hypotheses near that pose (4 mm, 0.05 rad): "truth among the hypotheses" (the
truth at weight 0.3, seven other objects at 0.1) and "truth absent" (eight other objects),
six draws each. For every clear candidate of ``info_gain_pad_grasp`` it sets the expected
number of predicted contacts (the score with ``contact_bonus=1`` less the pure gain, the same
candidates) beside the contacts the candidate gives when executed once on the true object,
with their rank correlation, and the contacts of 16 random pad-first grasps planned on the true
object, as the random strategy's are. Prints one JSON line per case; ``--out`` writes them all.
"""
import argparse
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import spearmanr

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import tactile_jax as tj  # noqa: E402
from tactile_jax.exploration import (InfoGainParams, cone_directions, info_gain_pad_grasp,  # noqa: E402
                                     random_pad_grasp)

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("object", nargs="?", default="pitcher")
ap.add_argument("--out", type=Path, default=None)
ap.add_argument("--plan-targets", type=int, default=InfoGainParams().plan_targets,
                help="surface targets each candidate's planner tries (exploration.info_gain.plan_targets)")
a = ap.parse_args()

db = tj.load_database("paper45", progress=False)
geom = tj.true_geometry_from_database(db)
g = tj.Gripper()
prof = tj.GROUND
cloud = tj.init_fused(jnp.zeros(3), tj.RunConfig().fusion).cloud
dirs = cone_directions()
names = list(db.names)
if a.object not in names:
    raise SystemExit(f"{a.object!r} is not a paper45 object; one of {', '.join(names)}")
truth = names.index(a.object)
T_true = jnp.eye(4)

@jax.jit
def choose(key, b_obj, b_T, b_lw, params):
    ch = info_gain_pad_grasp(key, g, geom, db.field, (b_obj, b_T, b_lw), cloud, dirs, jnp.zeros(3), prof, params)
    return ch.gain, ch.plans

@jax.jit
def execute(key, plans):
    keys = jax.random.split(key, plans.clear.shape[0])
    m = jax.vmap(lambda k, pl: tj.measure(k, g, geom, prof, jnp.int32(truth), T_true, pl))(keys, plans)
    return jnp.sum(m.valid, axis=1)

@jax.jit
def random_exec(key):
    ks = jax.random.split(key, 16)
    def one(k):
        k1, k2 = jax.random.split(k)
        pl = random_pad_grasp(k1, g, geom, jnp.int32(truth), T_true, prof.lead_pad)
        return jnp.sum(tj.measure(k2, g, geom, prof, jnp.int32(truth), T_true, pl).valid), pl.clear
    return jax.vmap(one)(ks)

rng = np.random.default_rng(0)
out = {}
for case in ("truth among the hypotheses", "truth absent"):
    pred_all, exe_all, chosen_pred, chosen_exe, rho = [], [], [], [], []
    for trial in range(6):
        others = [i for i in rng.choice(len(names), 9, replace=False) if i != truth][:8]
        objs = ([truth] + others[:7]) if case.startswith("truth among") else others[:8]
        lw = np.log(np.array([0.3] + [0.1] * 7) if case.startswith("truth among") else np.full(8, 1 / 8))
        # poses: near the true one, each shifted a few mm and turned a little
        Ts = []
        for _ in range(8):
            T = np.eye(4)
            T[:3, :3] = Rotation.from_rotvec(rng.normal(0, 0.05, 3)).as_matrix()
            T[:3, 3] = rng.normal(0, 0.004, 3)
            Ts.append(T)
        b = (jnp.array(objs, jnp.int32), jnp.array(np.stack(Ts), jnp.float32), jnp.array(lw, jnp.float32))
        key = jax.random.key(100 + trial)
        g0, plans = choose(key, *b, InfoGainParams(plan_targets=a.plan_targets))
        g1, _ = choose(key, *b, InfoGainParams(plan_targets=a.plan_targets, contact_bonus=1.0))
        pred, exe = np.asarray(g1 - g0), np.asarray(execute(jax.random.key(7 + trial), plans))
        ok = np.asarray(plans.clear) & np.isfinite(pred)
        pred_all += pred[ok].tolist(); exe_all += exe[ok].tolist()
        if ok.sum() > 2 and np.ptp(exe[ok]) > 0 and np.ptp(pred[ok]) > 0:    # a rank needs two values
            rho.append(spearmanr(pred[ok], exe[ok]).statistic)
        best = int(np.argmax(np.where(ok, np.asarray(g0), -np.inf)))
        chosen_pred.append(float(pred[best])); chosen_exe.append(int(exe[best]))
    out[case] = dict(candidates=len(pred_all), pred_mean=float(np.mean(pred_all)), pred_sd=float(np.std(pred_all)),
                     exec_mean=float(np.mean(exe_all)), exec_sd=float(np.std(exe_all)),
                     spearman_pooled=float(spearmanr(pred_all, exe_all).statistic),
                     spearman_per_step_median=float(np.median(rho)) if rho else None,
                     chosen_pred_mean=float(np.mean(chosen_pred)), chosen_exec_mean=float(np.mean(chosen_exe)))
    print(case, json.dumps(out[case]), flush=True)
n, clear = (np.asarray(x) for x in random_exec(jax.random.key(3)))
out["random grasps on the true object"] = dict(exec_mean=float(n[clear].mean()), exec_sd=float(n[clear].std()), grasps=int(clear.sum()))
print(json.dumps(out["random grasps on the true object"]))
if a.out:
    tj.files.write_json_atomic(a.out, dict(object=a.object, plan_targets=a.plan_targets, **out))
