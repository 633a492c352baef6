"""How alike the parts of a part database are, and the Fig. 19 rate a tie among them allows.

    python experiments/part_ambiguity.py [experiment=fig19 scale=medium] [--tol 0.002] [--out FILE]

Takes the part database of an experiment (the same hydra overrides as ``experiments.run``, so the
same cached database), registers every part's surface onto every other part
(``tactile_jax.analysis.part_fit_matrix``), and counts, for each part, the parts of other objects that fit
it within ``--tol`` (RMS). A region seen on such a part ties with all of them under eq. 6, so a
ranking that cannot break the tie finds a part of the right object among its top five only with
the chance ``tactile_jax.analysis.tie_chance`` gives. Prints, per object, its parts, how many parts of
other objects fit them (mean) and that chance (mean over its parts); writes the table and a
histogram. The residual matrix and the registrations are cached in the database cache folder
(``tactile_jax.analysis.load_part_fit``, the cache the count-bias corrections of part fitting read).

It then merges each object's congruent parts into classes (``tactile_jax.analysis.congruent_classes``:
parts of one object that fit each other both ways within ``--congruent-tol``) and reports, per
object, its classes, the ambiguity counted over classes (a merged ranking lists a class once),
and the mean distinctiveness e_p (``tactile_jax.analysis.distinctiveness``: 1 / the number of
objects whose parts a part fits within the last ``--tol``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import tactile_jax as tj
from benchlib import emit_table

CONF = Path(__file__).resolve().parent.parent / "conf"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("overrides", nargs="*", default=["experiment=fig19", "scale=medium"],
                    help="hydra overrides that select the experiment (and so the part database)")
    ap.add_argument("--tol", type=float, nargs="+", default=[0.0015, 0.002],
                    help="RMS residuals (m) under which a part fits (one column pair each)")
    ap.add_argument("--k", type=int, default=5, help="the top k of Fig. 19")
    ap.add_argument("--points", type=int, default=160, help="surface points per part")
    ap.add_argument("--congruent-tol", type=float, default=0.0015,
                    help="RMS residual (m) both ways under which two parts of one object are one class")
    ap.add_argument("--out", default="experiments/results/part_ambiguity.md")
    a = ap.parse_args()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = OmegaConf.to_container(compose("config", overrides=a.overrides), resolve=True)
    exp = tj.experiment_from_config(cfg)
    if exp.parts_scan is None:
        raise SystemExit(f"{' '.join(a.overrides)}: not a recognition-by-parts experiment (exploration=edges)")
    db = tj.load_experiment_database(exp)
    pdb, report = tj.load_part_database(db, None, exp.sensor_profile(), exp.parts_scan, exp.seed)
    P = pdb.n_parts
    out = Path(a.out)
    t0 = time.perf_counter()
    R, T = tj.analysis.load_part_fit(pdb, n_points=a.points, progress=True)
    secs = time.perf_counter() - t0
    po = np.asarray(pdb.part_object)
    ambs = [tj.analysis.part_ambiguity(R, po, t, a.k) for t in a.tol]
    rows = []
    for o, name in enumerate(db.names):
        sel = po == o
        row = [name, str(int(sel.sum()))]
        for amb in ambs:
            row += ([f"{amb['other'][sel].mean():.1f}", f"{amb['chance'][sel].mean():.2f}"] if sel.any()
                    else ["—", "—"])
        rows.append(row)
    cols = ["object", "parts"]
    for t in a.tol:
        cols += [f"fit by others ≤ {t * 1000:.1f} mm", f"tie chance ≤ {t * 1000:.1f} mm"]
    title = f"Part ambiguity of `{' '.join(a.overrides)}`: {P} parts, top {a.k}"
    text = emit_table(title, cols, rows)
    diag = np.diagonal(R) * 1000
    note = (f"Each part's {a.points} surface points were registered onto every part (8 starts, point-to-plane "
            f"ICP): {P * P} pairs, {secs:.0f} s (0 when the matrix was cached). A part's residual on itself, the "
            f"floor set by the distance field's interpolation, is {np.median(diag):.2f} mm (median; 95 %: "
            f"{np.percentile(diag, 95):.2f} mm). *Fit by others*: parts of other objects on which the part's "
            f"surface lies within the RMS residual (mean over the object's parts). *Tie chance*: the chance of a "
            f"part of the right object among the top {a.k} when the ranking is a uniform draw among the parts "
            f"that fit, the part itself included (mean over the object's parts). Whole parts are registered; a "
            f"region that covers only part of a part fits more parts, so both columns are lower bounds on "
            f"the ambiguity.")
    print(note)
    # congruence classes and distinctiveness (issue 24): the ambiguity after merging
    pc = tj.analysis.congruent_classes(R, po, a.congruent_tol)
    e = tj.analysis.distinctiveness(R, po, a.tol[-1])
    merged = tj.analysis.part_ambiguity(R, po, a.tol[-1], a.k, part_class=pc)
    before = ambs[-1]
    rows2 = []
    for o, name in enumerate(db.names):
        sel = po == o
        if not sel.any():
            continue
        n_cls = len(set(pc[sel].tolist()))
        rows2.append([name, str(int(sel.sum())), str(n_cls), f"{before['other'][sel].mean():.1f}",
                      f"{merged['other'][sel].mean():.1f}", f"{before['chance'][sel].mean():.2f}",
                      f"{merged['chance'][sel].mean():.2f}", f"{e[sel].mean():.2f}"])
    t_mm = a.tol[-1] * 1000
    text2 = emit_table(f"Congruence classes of `{' '.join(a.overrides)}`: {P} parts, "
                       f"{len(set(pc.tolist()))} classes (both ways ≤ {a.congruent_tol * 1000:.1f} mm)",
                       ["object", "parts", "classes", f"fit by others ≤ {t_mm:.1f} mm: parts",
                        "…: classes", "tie chance: parts", "tie chance: classes", "mean e_p"], rows2)
    note2 = (f"*Classes*: an object's parts that fit each other both ways within {a.congruent_tol * 1000:.1f} mm "
             f"(connected components). *Fit by others* and *tie chance* as above at {t_mm:.1f} mm, counted over "
             f"parts (before) and over classes (after merging). *e_p*: 1 / the number of objects with a part "
             f"that part p's surface fits within {t_mm:.1f} mm, its own included (mean over the object's parts; "
             f"over all parts {e.mean():.3f}, and {np.mean(e == 1.0):.2f} of the parts are unique, e_p = 1).")
    print(note2)
    with open(out, "a") as f:
        f.write(text + "\n\n" + note + "\n\n" + text2 + "\n\n" + note2 + "\n\n")
    amb = ambs[-1]
    fig_path = out.with_suffix(".png")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
        ax[0].hist(amb["other"], bins=30, color="C0")
        ax[0].set_xlabel(f"parts of other objects that fit a part (≤ {a.tol[-1] * 1000:.1f} mm)")
        ax[0].set_ylabel("parts")
        off = R[~np.eye(P, dtype=bool)] * 1000
        ax[1].hist(np.minimum(off, 10), bins=50, color="C1")
        for t in a.tol:
            ax[1].axvline(t * 1000, color="k", ls="--", lw=1)
        ax[1].set_xlabel("residual of a part on another (mm, clamped at 10)")
        fig.suptitle(f"part ambiguity: {P} parts")
        fig.tight_layout()
        fig.savefig(fig_path, dpi=120)
        print(f"figure: {fig_path}")
    except ImportError:
        pass


if __name__ == "__main__":
    main()
