"""Issue 25, point 3: calibrate and measure the "not in the database" decision.

    python experiments/open_set.py                          # ground profile, conf/experiment/open_set.yaml
    python experiments/open_set.py sensor=underwater
    python experiments/open_set.py scale=small experiment.objects=[pitcher,mug,random_000]   # minutes

1. Fetches 20 of pybullet's random objects into the cache (``tactile_jax.objects.
   fetch_pybullet_objects``) and runs ``experiment=open_set`` on paper45 + those 20: the 20 are
   never answerable, and every catalog object runs as given and left out of the database.
2. Reads the runs' fit residual (``fit_mm``: the RMS distance of the contacts to the answer's
   surface) and, per step, the AUROC of telling known runs from unknown ones by it (and, beside
   it, by the answer's whole log weight, eq. 6 × eq. 10).
3. Chooses the threshold on the known runs alone, at the step given (``--at``, 10): the smallest
   residual that calls at most 5 % of them unknown, both on all catalog objects and
   cross-validated (chosen on half of the objects, measured on the other half), and reports the
   rates at it: known answered unknown, left out answered unknown, never-in-the-database
   answered unknown, per step.
4. Writes ``<out>/open_set.md``, ``open_set.json`` and ``open_set.png`` (the residual per step
   by kind of run, with the threshold; ROC curves at ``--at``), and with ``--results FILE``
   the same Markdown there too.

Options (before the hydra overrides): ``--out DIR`` (default outputs/open_set/<profile>),
``--at STEP``, ``--max-false RATE`` (0.05), ``--results FILE``, ``--count N`` (random objects;
0: leave-one-out over the catalog alone), ``--statistic rms|p90|max|rms_wrist``. The
wrist-corrected RMS (``rms_wrist``: each grasp's patch moved by its MAP wrist offset first, for
the underwater profile's per-grasp wrist error) is recorded where the cloud keeps grasp ids:
``python experiments/open_set.py sensor=underwater +fusion.grasp_ids=true``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import tactile_jax as tj  # noqa: E402
from benchlib import compose_config, publish  # noqa: E402
from tactile_jax.experiment.config import LEFT_OUT  # noqa: E402
from tactile_jax.experiment.records import FIT_COLUMNS, FIT_LABELS  # noqa: E402


STATS = FIT_COLUMNS


def recorded_statistics(rows: list[dict]) -> dict[str, str]:
    """The fit statistics the runs recorded (statistic → column): the wrist-corrected RMS is empty
    where the cloud kept no grasp ids, and records older than a column lack it."""
    return {k: col for k, col in STATS.items() if rows and rows[0].get(col, "") != ""}


def table(rows: list[dict], n_steps: int) -> dict[str, dict]:
    """(runs, steps) arrays of each recorded fit statistic and of −answer_score per kind of run:
    ``known`` (a catalog object, present), ``left_out`` (a catalog object left out), ``never`` (an
    unknown object), with the object of each run."""
    stats = recorded_statistics(rows)
    out: dict = {}
    for r in rows:
        kind = ("left_out" if r["variant"].endswith(LEFT_OUT) else
                "never" if r["object"].startswith("random_") else "known")
        key = (r["variant"], r["object"], int(r["run"]))
        d = out.setdefault(kind, {})
        e = d.setdefault(key, {k: np.full(n_steps, np.inf) for k in (*stats, "misfit")})
        s = int(r["step"]) - 1
        for k, col in stats.items():
            e[k][s] = float(r[col])
        e["misfit"][s] = -float(r["answer_score"])
    return {kind: {"object": [key[1] for key in d], **{k: np.stack([v[k] for v in d.values()]) for k in (*stats, "misfit")}}
            for kind, d in out.items()}


def analyse(out: Path, at: int, max_false: float, statistic: str | None = None) -> dict:
    s = json.loads((out / "summary.json").read_text())
    n_steps = s["n_steps"]
    import csv
    with open(out / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    t = table(rows, n_steps)
    stats = recorded_statistics(rows)
    if statistic is not None and statistic not in stats:
        raise SystemExit(f"--statistic {statistic}: the runs of {out} did not record it (column "
                         f"{STATS[statistic]} is empty: rms_wrist needs +fusion.grasp_ids=true)")
    known, unknown = t["known"], {k: t[k] for k in ("left_out", "never") if k in t}
    i = at - 1
    res = {"profile": s["profile"], "db": s["db"], "n_steps": n_steps, "at": at, "max_false": max_false,
           "runs": {k: int(len(v["object"])) for k, v in t.items()},
           "recognised_known": [float(x) for x in _correct(rows, n_steps)], "auroc": {}, "auroc_by_kind": {}}
    for k in (*stats, "misfit"):
        both = np.concatenate([u[k] for u in unknown.values()])
        res["auroc"][k] = [tj.auroc(known[k][:, j], both[:, j]) for j in range(n_steps)]
        res["auroc_by_kind"][k] = {kind: [tj.auroc(known[k][:, j], u[k][:, j]) for j in range(n_steps)]
                                   for kind, u in unknown.items()}
    # the decision's statistic: the one asked for, else the one that separates best at step `at`
    stat = statistic or max(stats, key=lambda k: res["auroc"][k][i])
    res["statistic"] = stat
    tau = tj.threshold_at_rate(known[stat][:, i], max_false)
    res["threshold_mm"] = tau
    res["rates"] = {k: (v[stat] > tau).mean(0).tolist() for k, v in t.items()}
    # cross-validated: the threshold chosen on half of the catalog objects, the known rate
    # measured on the other half (and the two halves swapped)
    names = sorted(set(known["object"]))
    halves = [set(names[0::2]), set(names[1::2])]
    obj = np.asarray(known["object"])
    cv = []
    for a, b in (halves, halves[::-1]):
        tau_a = tj.threshold_at_rate(known[stat][np.isin(obj, list(a)), i], max_false)
        cv.append({"threshold_mm": tau_a,
                   "known": float((known[stat][np.isin(obj, list(b)), i] > tau_a).mean()),
                   **{k: float((u[stat][:, i] > tau_a).mean()) for k, u in unknown.items()}})
    res["cross_validated"] = cv
    # which catalog objects are hard to leave out: the share of their left-out runs called unknown
    if "left_out" in t:
        lo = t["left_out"]
        res["left_out_by_object"] = {n: float((lo[stat][np.asarray(lo["object"]) == n, i] > tau).mean())
                                     for n in sorted(set(lo["object"]))}
        res["known_by_object"] = {n: float((known[stat][obj == n, i] > tau).mean()) for n in names}
        res["left_out_answers"] = _answers(rows, at)
    return res


def _correct(rows, n_steps):
    """Top-1 of the known runs per step (the closed-set rate, for reference)."""
    hit = np.zeros(n_steps)
    n = np.zeros(n_steps)
    for r in rows:
        if not r["variant"].endswith(LEFT_OUT) and not r["object"].startswith("random_"):
            s = int(r["step"]) - 1
            hit[s] += r["correct"] == "1"
            n[s] += 1
    return hit / np.maximum(n, 1)


def _answers(rows, at):
    """For each left-out object, the answers its runs gave at step ``at`` (what stood in for it)."""
    out: dict = {}
    for r in rows:
        if r["variant"].endswith(LEFT_OUT) and int(r["step"]) == at:
            out.setdefault(r["object"], []).append(r["answer"] or "—")
    return {k: sorted(set(v), key=lambda a: (-v.count(a), a))[:3] for k, v in out.items()}


def figure(res: dict, out: Path, t: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    stat = res["statistic"]
    steps = np.arange(1, res["n_steps"] + 1)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = {"known": "tab:blue", "left_out": "tab:orange", "never": "tab:red"}
    labels = {"known": "in the database", "left_out": "left out of it", "never": "never in it (pybullet)"}
    for k, v in t.items():
        f = np.where(np.isfinite(v[stat]), v[stat], np.nan)
        q = np.nanpercentile(f, [25, 50, 75], axis=0)
        ax[0].plot(steps, q[1], color=colours[k], label=f"{labels[k]} ({len(f)} runs)")
        ax[0].fill_between(steps, q[0], q[2], color=colours[k], alpha=0.2)
    ax[0].axhline(res["threshold_mm"], color="k", ls="--", lw=1, label=f"threshold {res['threshold_mm']:.2f} mm")
    ax[0].set(xlabel="exploration step", ylabel=f"answer's fit, {stat} of the contact distances (mm)", yscale="log",
              title=f"Open set, {res['profile']}: median and quartiles")
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator, ScalarFormatter
    ax[0].yaxis.set_major_locator(FixedLocator([0.5, 1, 1.5, 2, 3, 4, 6, 8, 12, 16, 24, 32]))
    ax[0].yaxis.set_major_formatter(ScalarFormatter())
    ax[0].yaxis.set_minor_locator(NullLocator())
    ax[0].yaxis.set_minor_formatter(NullFormatter())
    ax[0].legend(fontsize=8)
    i = res["at"] - 1
    kn = t["known"][stat][:, i]
    for k in ("left_out", "never"):
        if k not in t:
            continue
        u = t[k][stat][:, i]
        thr = np.unique(np.concatenate([kn, u, [np.inf]]))
        fpr = [(kn > x).mean() for x in thr]
        tpr = [(u > x).mean() for x in thr]
        ax[1].plot([1.0] + fpr, [1.0] + tpr, color=colours[k],
                   label=f"{labels[k]}: AUROC {res['auroc_by_kind'][stat][k][i]:.3f}")
    ax[1].plot([0, 1], [0, 1], color="0.7", lw=0.8)
    ax[1].set(xlabel="known objects called unknown", ylabel="unknown objects called unknown",
              title=f"ROC of the fit ({stat}) at step {res['at']}")
    ax[1].legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(out / "open_set.png", dpi=120)
    plt.close(fig)


def markdown(res: dict, machine: str) -> str:
    n = res["n_steps"]
    shown = [s for s in (1, 2, 3, 5, 7, 10, 15, 20) if s <= n]
    row = lambda label, v: f"| {label} | " + " | ".join(f"{v[s - 1]:.3f}" for s in shown) + " |"
    names = {**FIT_LABELS, "misfit": "−log(eq. 6 × eq. 10)"}
    L = [f"## Open set, {res['profile']} profile ({machine})", "",
         f"Database {res['db']}; runs: " + ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in res["runs"].items())
         + f". The decision reads the **{names[res['statistic']]}** of the answer's contact distances; its "
         f"threshold, chosen on the known runs at step {res['at']} (at most {res['max_false']:.0%} called unknown), "
         f"is **{res['threshold_mm']:.2f} mm**.", "",
         "| quantity | " + " | ".join(f"step {s}" for s in shown) + " |", "|---|" + "---:|" * len(shown),
         row("top-1 of the known runs (closed set)", res["recognised_known"])]
    for k, v in res["auroc"].items():
        L.append(row(f"AUROC, {names[k]} (known vs all unknown)", v))
    for k, v in res["auroc_by_kind"][res["statistic"]].items():
        L.append(row(f"AUROC, {names[res['statistic']]}, known vs {k.replace('_', ' ')}", v))
    for k, v in res["rates"].items():
        L.append(row(f"{k.replace('_', ' ')} called unknown at the threshold", v))
    L += ["", f"Cross-validated at step {res['at']} (threshold chosen on half of the catalog objects, rates on the other half):", "",
          "| threshold (mm) | known called unknown | " + " | ".join(f"{k.replace('_', ' ')} called unknown" for k in res["cross_validated"][0] if k not in ("threshold_mm", "known")) + " |",
          "|---:|---:|" + "---:|" * (len(res["cross_validated"][0]) - 2)]
    for c in res["cross_validated"]:
        L.append(f"| {c['threshold_mm']:.2f} | {c['known']:.2f} | " + " | ".join(f"{v:.2f}" for k, v in c.items() if k not in ("threshold_mm", "known")) + " |")
    if "left_out_by_object" in res:
        hard = sorted(res["left_out_by_object"].items(), key=lambda kv: kv[1])[:8]
        L += ["", f"The catalog objects hardest to leave out (share of their left-out runs called unknown at step "
              f"{res['at']}, and the answers that stood in for them):", "",
              "| object | left out, called unknown | stood in | known, called unknown |", "|---|---:|---|---:|"]
        for name, v in hard:
            L.append(f"| {name} | {v:.2f} | {', '.join(res['left_out_answers'].get(name, []))} | "
                     f"{res['known_by_object'].get(name, float('nan')):.2f} |")
    return "\n".join(L) + "\n"


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--at", type=int, default=10)
    p.add_argument("--max-false", type=float, default=0.05)
    p.add_argument("--results", type=Path, default=None)
    p.add_argument("--count", type=int, default=20)
    p.add_argument("--analyse-only", action="store_true", help="read an existing --out folder")
    p.add_argument("--statistic", choices=tuple(STATS), default=None,
                   help="the fit statistic of the decision (default: the one of the best AUROC at --at)")
    a, overrides = p.parse_known_args(argv)
    if not a.analyse_only:
        if a.count > 0:
            folder = tj.objects.fetch_pybullet_objects(
                tj.objects.default_cache_dir() / "pybullet" / f"random_000-{a.count - 1:03d}", "random", a.count)
            cfg = compose_config(["experiment=open_set", f"db.folder={folder}"] + overrides)
        else:           # leave-one-out over the catalog alone: no objects from outside it
            cfg = compose_config(["experiment=open_set", "experiment.open_set.unknown_folder=false"] + overrides)
            cfg["experiment"]["objects"] = [n for n in cfg["experiment"]["objects"] if not n.startswith("random_")]
        exp = tj.experiment_from_config(cfg)    # rms_wrist without grasp ids fails here, before any run
        if a.statistic == "rms_wrist" and exp.open_set.statistic != "rms_wrist" and \
                not all(v.run.fusion.grasp_ids for v in exp.variants):
            raise SystemExit("--statistic rms_wrist: the runs would keep no grasp ids; add +fusion.grasp_ids=true")
        out = a.out or ROOT / "outputs" / "open_set" / exp.profile
        tj.run_experiment(exp, out)
    else:
        out = a.out
    res = analyse(Path(out), a.at, a.max_false, a.statistic)
    import csv
    with open(Path(out) / "runs.csv", newline="") as f:
        t = table(list(csv.DictReader(f)), res["n_steps"])
    figure(res, Path(out), t)
    import jax
    d = jax.devices()[0]
    machine = f"{d.platform}: {getattr(d, 'device_kind', d.platform)}, {os.cpu_count()} CPU cores"
    md = markdown(res, machine)
    (Path(out) / "open_set.md").write_text(md)
    (Path(out) / "open_set.json").write_text(json.dumps(res, indent=1))
    publish(md, a.results)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
