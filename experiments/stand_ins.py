"""Issue 25, point 3: how close the catalog's best stand-in for each object comes, and so how
much of the open-set decision any fit statistic can deliver, without the filter.

    python experiments/stand_ins.py                       # underwater's wrist error, one pad per grasp
    python experiments/stand_ins.py --pads 3              # three patches per grasp share one offset
    python experiments/stand_ins.py --wrist-sigma 0.0005 --statistic rms   # the ground's arm

The open-set decision calls a run *unknown* when the answer's contacts fit its surface worse
than a threshold chosen on known runs. A left-out object is caught only if no other catalog
object, at any pose, fits its contacts as well as a right answer would. This script measures
that directly, on synthetic contact clouds, with the library's own kernels and no sensing or
filter (seconds, not a GPU protocol):

1. For each catalog object a and each of ``--draws`` draws: ``--grasps`` grasps, each of
   ``--pads`` patches (the fine cloud's points within ``--radius`` of a random centre on a's
   surface, at most ``--points`` of them). Each grasp's patches move by one wrist offset
   drawn from N(0, ``--wrist-sigma``² I), and every point by N(0, ``--point-noise``² I): the
   underwater profile's per-grasp arm error (5 mm) and its sensels' noise.
2. Every catalog object b is registered to that cloud (``tj.analysis.part_fit``: point-to-plane
   ICP from eight initial rotations, the best kept, each distance clamped at 1 cm) and its fit
   measured as the runs measure an answer (``tj.estimation.answer_fit``: the RMS, and with the
   grasp ids the wrist-corrected RMS, each grasp's patches moved by their MAP offset under the
   estimator's prior ``--prior-sigma`` against ``--point-sigma``).
3. b = a is the right answer; the best b ≠ a is the best stand-in the catalog offers when a is
   left out. The threshold is chosen on the right answers (at most ``--max-false`` of them
   above it) and each object is *caught* in the share of its draws whose best stand-in fits
   worse than it.

With ``--runs FILE.json`` (an ``experiments/open_set.py`` result) the modelled share caught per
object is set beside the one the runs measured (Spearman's ρ over the objects), so the model
can be checked against the protocol before its counterfactuals are trusted. The registration
searches far less than BRICPPF (eight starts against Batch RANSAC's proposals), so a stand-in
here fits at most as well as it could: the modelled share caught is an upper bound of what the
statistic can catch, up to the model's patches.

Writes ``<out>/stand_ins.json`` (per object: right and stand-in fits per draw, the best
stand-in's name, the share caught) and ``stand_ins.png`` (modelled against measured, when
``--runs`` is given; the fits by object otherwise), and prints the table.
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

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import tactile_jax as tj  # noqa: E402
from benchlib import machine_label  # noqa: E402


def patch_clouds(db, draws: int, grasps: int, pads: int, points: int, radius: float,
                 wrist_sigma: float, point_noise: float, seed: int):
    """(O, D, M, 3) synthetic contacts in each object's frame, (O, D, M) mask and grasp ids
    (M = grasps · pads · points; NumPy, a draw per object and index from one seed)."""
    fine, fmask = np.asarray(db.fine_points), np.asarray(db.fine_mask)
    O = fine.shape[0]
    M = grasps * pads * points
    P = np.zeros((O, draws, M, 3), np.float32)
    mask = np.zeros((O, draws, M), bool)
    gid = np.full((O, draws, M), -1, np.int32)
    for o in range(O):
        cloud = fine[o][fmask[o]]
        if len(cloud) == 0:
            raise ValueError(f"stand_ins: object {db.names[o]!r} has an empty fine cloud")
        for d in range(draws):
            rng = np.random.default_rng([seed, o, d])
            for g in range(grasps):
                offset = rng.normal(0.0, wrist_sigma, 3)
                for k in range(pads):
                    centre = cloud[rng.integers(len(cloud))]
                    near = np.nonzero(np.linalg.norm(cloud - centre, axis=1) <= radius)[0]
                    take = rng.choice(near, min(points, len(near)), replace=False)
                    s = (g * pads + k) * points
                    n = len(take)
                    P[o, d, s:s + n] = cloud[take] + offset + rng.normal(0.0, point_noise, (n, 3))
                    mask[o, d, s:s + n] = True
                    gid[o, d, s:s + n] = g
    return P, mask, gid


def fit_table(db, P, mask, gid, point_sigma: float, prior_sigma: float, shifts: int = 2) -> np.ndarray:
    """(O, D, O, 2): [a, d, b] the RMS and the wrist-corrected RMS (m) of draw d of object a's
    cloud on object b after b's best registration to it. ``shifts``: how many MAP shifts the
    correction takes (2: ``answer_fit``'s, the statistic the runs record; otherwise
    ``likelihood.wrist_corrected`` that many times, then the plain RMS of the moved contacts)."""
    O = P.shape[0]

    def one_pair(db, p, m, g, b):
        _, T_b_a = tj.analysis.part_fit(db.field, db.fine_points, db.fine_normals, p, m, b)
        T_a_b = tj.geometry.se3.inverse(T_b_a)          # b's pose in a's frame, where the contacts are
        if shifts == 2:
            fit = tj.estimation.answer_fit(db, b, T_a_b, p, m, 0.2, grasp=g,
                                           point_sigma=point_sigma, wrist_sigma=prior_sigma)
            return fit[jnp.array([0, 3])]
        moved = p
        for _ in range(shifts):                         # static
            moved, _ = tj.estimation.likelihood.wrist_corrected(db.field, db.fine_points, db.fine_normals, b, T_a_b,
                                                                moved, m, g, point_sigma, prior_sigma)
        return jnp.stack([tj.estimation.answer_fit(db, b, T_a_b, p, m, 0.2)[0],
                          tj.estimation.answer_fit(db, b, T_a_b, moved, m, 0.2)[0]])

    # the database is an argument, not a constant folded into the program (which would put its
    # ~175 MB of arrays into every persistent-cache entry)
    @jax.jit
    def one_cloud(db, p, m, g):
        return jax.vmap(lambda b: one_pair(db, p, m, g, b))(jnp.arange(O))

    out = np.empty(P.shape[:2] + (O, 2), np.float64)
    from tqdm.auto import tqdm
    for a in tqdm(range(O), desc="stand-in fits", unit="object"):
        for d in range(P.shape[1]):
            out[a, d] = np.asarray(one_cloud(db, jnp.asarray(P[a, d]), jnp.asarray(mask[a, d]), jnp.asarray(gid[a, d])))
    return out


def decide(fits: np.ndarray, column: int, max_false: float):
    """The right answers' fits (O, D), the best stand-ins' (O, D) and their names' indices, the
    threshold (at most ``max_false`` of the right answers above it) and the share caught (O,)."""
    f = fits[..., column]
    O = f.shape[0]
    right = f[np.arange(O), :, np.arange(O)]                       # (O, D)
    others = f.copy()
    others[np.arange(O), :, np.arange(O)] = np.inf
    best = others.min(axis=2)
    who = others.argmin(axis=2)
    threshold = float(np.quantile(right, 1.0 - max_false))
    return right, best, who, threshold, (best > threshold).mean(axis=1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default="paper45", help="a catalog subset or a database folder")
    ap.add_argument("--draws", type=int, default=8)
    ap.add_argument("--grasps", type=int, default=10, help="grasps per cloud (the decision's step 10)")
    ap.add_argument("--pads", type=int, default=1, help="patches per grasp sharing its wrist offset")
    ap.add_argument("--points", type=int, default=24, help="contacts per patch at most")
    ap.add_argument("--radius", type=float, default=0.012, help="patch radius (m): 24 of the pad's 5 mm sensels cover about 2.5 × 2.5 cm")
    ap.add_argument("--wrist-sigma", type=float, default=0.005, help="the simulated wrist error σ per axis (m)")
    ap.add_argument("--point-noise", type=float, default=0.001, help="σ of each contact's noise (m)")
    ap.add_argument("--prior-sigma", type=float, default=0.005, help="the correction's prior, estimator.wrist_sigma (m)")
    ap.add_argument("--point-sigma", type=float, default=0.0013, help="estimator.point_sigma (m)")
    ap.add_argument("--statistic", choices=("rms", "rms_wrist"), default="rms_wrist")
    ap.add_argument("--shifts", type=int, default=2, help="MAP shifts of the correction (2: the recorded statistic's)")
    ap.add_argument("--max-false", type=float, default=0.05)
    ap.add_argument("--runs", type=Path, default=None, help="an open_set.py JSON to compare with")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("outputs/stand_ins"))
    args = ap.parse_args(argv)
    for name in ("draws", "grasps", "pads", "points", "shifts"):
        if getattr(args, name) < 1:
            ap.error(f"--{name}: at least 1, got {getattr(args, name)}")
    for name in ("radius", "wrist_sigma", "point_noise", "prior_sigma", "point_sigma"):
        if not getattr(args, name) >= 0:
            ap.error(f"--{name.replace('_', '-')}: a distance ≥ 0 in metres, got {getattr(args, name)}")
    measured = None
    if args.runs is not None:
        if not args.runs.is_file():
            ap.error(f"--runs: no such file {args.runs} (an experiments/open_set.py open_set.json)")
        measured = json.loads(args.runs.read_text())
        if "left_out_by_object" not in measured:
            ap.error(f"--runs: {args.runs} has no 'left_out_by_object' (not an open_set.py result)")
    args.out.mkdir(parents=True, exist_ok=True)

    t0 = time.time()
    folder = Path(args.objects)
    db = tj.load_database(folder=folder) if folder.is_dir() else tj.load_database(args.objects)
    print(f"database {args.objects}: {len(db.names)} objects ({time.time() - t0:.0f} s)", flush=True)
    P, mask, gid = patch_clouds(db, args.draws, args.grasps, args.pads, args.points, args.radius,
                                args.wrist_sigma, args.point_noise, args.seed)
    t1 = time.time()
    fits = fit_table(db, P, mask, gid, args.point_sigma, args.prior_sigma, args.shifts)
    seconds = time.time() - t1
    column = {"rms": 0, "rms_wrist": 1}[args.statistic]
    right, best, who, threshold, caught = decide(fits, column, args.max_false)
    names = list(db.names)

    per_object = {}
    for o, name in enumerate(names):
        stand_in = names[int(np.bincount(who[o], minlength=len(names)).argmax())]
        row = {"right_mm": (1e3 * right[o]).round(3).tolist(), "stand_in_mm": (1e3 * best[o]).round(3).tolist(),
               "stand_in": stand_in, "caught": float(caught[o])}
        if measured is not None and name in measured["left_out_by_object"]:
            row["measured_caught"] = float(measured["left_out_by_object"][name])
        per_object[name] = row
    order = np.argsort(caught, kind="stable")
    rho = None
    if measured is not None:
        from scipy.stats import spearmanr
        both = [(r["caught"], r["measured_caught"]) for r in per_object.values() if "measured_caught" in r]
        if len(both) >= 3:
            rho = float(spearmanr(*zip(*both)).statistic)

    lines = [f"## Stand-ins, modelled ({machine_label()}, jax {jax.__version__})", "",
             f"{len(names)} objects × {args.draws} draws of {args.grasps} grasps × {args.pads} patch(es) of ≤ "
             f"{args.points} contacts within {1e3 * args.radius:.0f} mm; wrist error σ {1e3 * args.wrist_sigma:.1f} mm "
             f"per grasp, contact noise σ {1e3 * args.point_noise:.1f} mm; statistic **{args.statistic}** "
             f"(prior {1e3 * args.prior_sigma:.1f} mm, {args.shifts} MAP shifts); fits {seconds:.0f} s.", "",
             f"Threshold on the right answers (≤ {args.max_false:.0%} above): **{1e3 * threshold:.2f} mm**. "
             f"Right answers' median {1e3 * np.median(right):.2f} mm; best stand-ins' median {1e3 * np.median(best):.2f} mm. "
             f"Left-out objects caught: **{caught.mean():.2f}** (objects caught in ≥ 90 % of draws: "
             f"{int((caught >= 0.9).sum())} of {len(names)})."
             + (f" Spearman ρ against the runs' per-object share: {rho:.2f}." if rho is not None else ""), "",
             "| object | right answer, median (mm) | best stand-in, median (mm) | stand-in (most often) | caught, modelled |"
             + (" caught, runs |" if measured is not None else ""),
             "|---|---:|---:|---|---:|" + ("---:|" if measured is not None else "")]
    for o in order:
        r = per_object[names[o]]
        lines.append(f"| {names[o]} | {np.median(r['right_mm']):.2f} | {np.median(r['stand_in_mm']):.2f} | {r['stand_in']} | "
                     f"{r['caught']:.2f} |" + (f" {r['measured_caught']:.2f} |" if "measured_caught" in r else
                                               (" — |" if measured is not None else "")))
    md = "\n".join(lines) + "\n"
    print(md)
    result = {"machine": machine_label(), "jax": jax.__version__, "args": {k: (str(v) if isinstance(v, Path) else v)
                                                                         for k, v in vars(args).items()},
              "seconds": seconds, "threshold_mm": 1e3 * threshold, "caught": float(caught.mean()),
              "right_median_mm": 1e3 * float(np.median(right)), "stand_in_median_mm": 1e3 * float(np.median(best)),
              "spearman_rho": rho, "per_object": per_object}
    tmp = args.out / "stand_ins.json.tmp"
    tmp.write_text(json.dumps(result, indent=1))
    os.replace(tmp, args.out / "stand_ins.json")
    (args.out / "stand_ins.md").write_text(md)
    plot(per_object, threshold, args, args.out / "stand_ins.png")
    print(f"wrote {args.out}/stand_ins.json, .md, .png")


def plot(per_object: dict, threshold: float, args, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    names = sorted(per_object, key=lambda n: np.median(per_object[n]["stand_in_mm"]))
    fig, axes = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [2, 1]})
    ax = axes[0]
    x = np.arange(len(names))
    ax.scatter(np.repeat(x, len(per_object[names[0]]["right_mm"])),
               np.concatenate([per_object[n]["right_mm"] for n in names]), s=6, c="tab:green", label="right answer")
    ax.scatter(np.repeat(x, len(per_object[names[0]]["stand_in_mm"])),
               np.concatenate([per_object[n]["stand_in_mm"] for n in names]), s=6, c="tab:red", label="best stand-in")
    ax.axhline(1e3 * threshold, color="k", lw=0.8, ls="--", label=f"threshold {1e3 * threshold:.2f} mm")
    ax.set_xticks(x, names, rotation=90, fontsize=7)
    ax.set_ylabel(f"{args.statistic} (mm)")
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax.yaxis.set_minor_formatter(matplotlib.ticker.ScalarFormatter())
    ax.set_title(f"{args.grasps} grasps × {args.pads} patch(es), wrist σ {1e3 * args.wrist_sigma:.1f} mm")
    ax.legend(fontsize=8)
    ax = axes[1]
    pairs = [(r["caught"], r["measured_caught"], n) for n, r in per_object.items() if "measured_caught" in r]
    if pairs:
        m, r_, n_ = zip(*pairs)
        ax.scatter(m, r_, s=12)
        for a, b, n in pairs:
            if b < 0.3 or abs(a - b) > 0.6:
                ax.annotate(n, (a, b), fontsize=6, xytext=(3, 0), textcoords="offset points")
        ax.plot([0, 1], [0, 1], "k:", lw=0.8)
        ax.set_xlabel("caught, modelled")
        ax.set_ylabel("caught, measured in the runs")
        ax.set_title("left-out objects caught")
    else:
        ax.hist([np.median(per_object[n]["stand_in_mm"]) for n in names], bins=20)
        ax.set_xlabel("best stand-in's median fit (mm)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
