"""Set experiment folders side by side: pooled top-1 per step with its Wilson interval, and the
share of runs missed by search and by the model (the summaries' "Why runs miss" diagnosis).

    python experiments/compare_runs.py LABEL=DIR[,DIR...] LABEL=DIR ... --out FIGURE.png [--md TABLE.md] [--steps 1,3,5]

Each LABEL (without "=") names one setting; its DIRs (folders written by ``python -m experiments.run``) are
pooled, for instance one folder per object of the same setting. ``DIR@PREFIX`` keeps only the
variants of that folder whose label starts with PREFIX (``paper/fig13@case d``; ``@parts$`` the
variant labelled exactly ``parts``); a folder of
several variants needs it, since pooling different estimators would mean nothing. Settings that ran different
numbers of steps are compared over the steps they share. Prints the Markdown table of every
step, or of ``--steps`` (and writes it with ``--md``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import tactile_jax as tj  # noqa: E402


def _picks(label: str, prefix: str | None) -> bool:
    """Whether a variant label is kept: all without a prefix; a prefix ending in "$" is the whole label."""
    if prefix is None:
        return True
    return label == prefix[:-1] if prefix.endswith("$") else label.startswith(prefix)


def _one_variant(f: Path, variants: set, prefix: str | None) -> None:
    """Refuses a folder of several variants unless a prefix picks one, and a prefix that picks none."""
    if prefix is not None and not variants:
        raise SystemExit(f"{f}: no variant starts with {prefix!r}")
    if len(variants) > 1:
        raise SystemExit(f"{f}: holds the variants {sorted(variants)}; pick one with DIR@PREFIX")


def _from_runs(f: Path, prefix: str | None = None):
    """Per-step counts (hits, search misses, model misses) and the run count of one runs.csv."""
    runs: dict = {}
    with open(f, newline="") as fh:
        for r in csv.DictReader(fh):
            if not _picks(r["variant"], prefix):
                continue
            runs.setdefault((r["variant"], r["object"], int(r["run"])), {})[int(r["step"])] = r
    _one_variant(f, {v for v, _, _ in runs}, prefix)
    if not runs:
        raise SystemExit(f"{f}: holds no runs")
    n_steps = max(max(s) for s in runs.values())
    hit, search, model = (np.zeros((len(runs), n_steps), bool) for _ in range(3))
    for i, steps in enumerate(runs.values()):
        for s, r in steps.items():
            ok = r["correct"] == "1"
            hit[i, s - 1] = ok
            if not ok and r["true_score"]:       # as the summaries: no answer counts as the model's
                truth_better = float(r["true_score"]) > float(r["answer_score"] or "nan")
                search[i, s - 1], model[i, s - 1] = truth_better, not truth_better
    return hit.sum(0), search.sum(0), model.sum(0), len(runs)


def _from_summary(f: Path, prefix: str | None = None):
    """The same from a summary.json alone (a folder whose runs.csv did not come back): its one
    pooled group ("all", or the only group), with the shares turned back into counts."""
    s = json.loads(f.read_text())
    groups = [g for g in s["groups"] if _picks(str(g.get("variant", "")), prefix)]
    _one_variant(f, {g.get("variant") for g in groups}, prefix)
    groups = [g for g in groups if g["object"] == "all"] or groups
    if len(groups) != 1 or "search_failures" not in groups[0]:
        raise SystemExit(f"{f}: no runs.csv beside it, and no single diagnosed group to read instead")
    g, n = groups[0], groups[0]["runs"]
    count = lambda v: np.rint(np.asarray(v) * n).astype(int)
    return count(g["rate"]), count(g["search_failures"]), count(g["model_failures"]), n


def read_setting(dirs: list):
    """Per-step counts of recognised runs, search misses and model misses, and the number of
    runs, pooled over ``dirs`` (each one's runs.csv, else its summary.json), over the steps that
    every folder ran."""
    parts = []
    for d in dirs:
        d, _, prefix = str(d).partition("@")
        d, prefix = Path(d), (prefix or None)
        if (d / "runs.csv").is_file():
            parts.append(_from_runs(d / "runs.csv", prefix))
        elif (d / "summary.json").is_file():
            parts.append(_from_summary(d / "summary.json", prefix))
        else:
            raise SystemExit(f"{d}: no runs.csv or summary.json (give folders written by python -m experiments.run)")
    k = min(len(p[0]) for p in parts)
    return tuple(sum(p[i][:k] for p in parts) for i in range(3)) + (sum(p[3] for p in parts),)


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("settings", nargs="+", help="LABEL=DIR[,DIR...]")
    p.add_argument("--out", type=Path, required=True, help="the figure (PNG)")
    p.add_argument("--md", type=Path, default=None, help="also write the table here")
    p.add_argument("--steps", default=None, help="the steps the table shows (comma-separated; default all)")
    a = p.parse_args(argv)
    data = {}
    for s in a.settings:
        if "=" not in s:
            raise SystemExit(f"{s!r}: give LABEL=DIR[,DIR...]")
        label, dirs = s.split("=", 1)
        data[label] = read_setting([Path(x) for x in dirs.split(",")])
    n_steps = min(len(v[0]) for v in data.values())             # the steps every setting ran
    shown = list(range(1, n_steps + 1)) if a.steps is None else [int(x) for x in a.steps.split(",")]
    bad = [x for x in shown if not 1 <= x <= n_steps]
    if bad:
        raise SystemExit(f"--steps {bad}: the settings share steps 1-{n_steps}")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    x = np.arange(1, n_steps + 1)
    # one legend of the settings under both panels (colours), and the right panel's own key for
    # its two line styles, so that many settings stay readable
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8 + 0.22 * len(data)))
    lines = ["| setting | runs | " + " | ".join(f"step {s}" for s in shown) + " |",
             "|---|---:|" + "---:|" * len(shown)]
    for label, (hits, search, model, n) in data.items():
        hits, search, model = hits[:n_steps], search[:n_steps], model[:n_steps]
        ci = tj.metrics.rate_ci(np.arange(n)[:, None] < hits[None, :], axis=0)   # Wilson from the counts
        l, = ax[0].plot(x, ci.value, "o-", label=label)
        ax[0].fill_between(x, ci.lo, ci.hi, color=l.get_color(), alpha=0.15)
        ax[1].plot(x, search / n, "o-", color=l.get_color())
        ax[1].plot(x, model / n, "s--", color=l.get_color())
        cells = list(zip(ci.value, ci.lo, ci.hi, search / n, model / n))
        lines.append(f"| {label} | {n} | " + " | ".join(
            "{:.2f} [{:.2f}, {:.2f}]; {:.2f} / {:.2f}".format(*cells[s - 1]) for s in shown) + " |")
    for axis in ax:
        axis.set_xticks(x)
    ax[0].set(xlabel="grasp", ylabel="top-1 recognition (95 % Wilson)", ylim=(0, 1.02))
    ax[1].set(xlabel="grasp", ylabel="share of runs missed", ylim=(0, 1.02))
    ax[1].legend(handles=[plt.Line2D([], [], color="gray", marker="o", ls="-", label="search"),
                          plt.Line2D([], [], color="gray", marker="s", ls="--", label="model")], fontsize=8)
    handles, labels = ax[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=1 if len(data) > 4 else len(data), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.22 * len(data) / (3.8 + 0.22 * len(data)) + 0.02, 1, 1))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=120)
    md = "\n".join(lines + ["", "Each cell: top-1 [95 % Wilson]; share missed by search / by the model."]) + "\n"
    print(md)
    if a.md:
        a.md.write_text(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
