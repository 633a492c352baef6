"""Set experiment folders side by side: pooled top-1 per step with its Wilson interval, and the
share of runs missed by search and by the model (the summaries' "Why runs miss" diagnosis).

    python experiments/compare_runs.py LABEL=DIR[,DIR...] LABEL=DIR ... --out FIGURE.png [--md TABLE.md]

Each LABEL names one setting; its DIRs (folders written by ``python -m experiments.run``) are
pooled, for instance one folder per object of the same setting. Every setting must have run
the same number of steps. Prints the Markdown table (and writes it with ``--md``).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import tactile_jax as tj  # noqa: E402


def read_setting(dirs: list[Path]):
    """(runs, steps) arrays: recognised, search miss and model miss, pooled over ``dirs``."""
    runs: dict = {}
    for d in dirs:
        f = d / "runs.csv"
        if not f.is_file():
            raise SystemExit(f"{f}: no runs.csv (give folders written by python -m experiments.run)")
        with open(f, newline="") as fh:
            for r in csv.DictReader(fh):
                key = (str(d), r["variant"], r["object"], int(r["run"]))
                runs.setdefault(key, {})[int(r["step"])] = r
    if not runs:
        raise SystemExit(f"{', '.join(map(str, dirs))}: the runs.csv files hold no runs")
    n_steps = max(max(s) for s in runs.values())
    hit, search, model = (np.zeros((len(runs), n_steps), bool) for _ in range(3))
    for i, steps in enumerate(runs.values()):
        for s, r in steps.items():
            ok = r["correct"] == "1"
            hit[i, s - 1] = ok
            if not ok and r["true_score"]:       # as the summaries: no answer counts as the model's
                truth_better = float(r["true_score"]) > float(r["answer_score"] or "nan")
                search[i, s - 1], model[i, s - 1] = truth_better, not truth_better
    return hit, search, model


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("settings", nargs="+", help="LABEL=DIR[,DIR...]")
    p.add_argument("--out", type=Path, required=True, help="the figure (PNG)")
    p.add_argument("--md", type=Path, default=None, help="also write the table here")
    a = p.parse_args(argv)
    data = {}
    for s in a.settings:
        if "=" not in s:
            raise SystemExit(f"{s!r}: give LABEL=DIR[,DIR...]")
        label, dirs = s.split("=", 1)
        data[label] = read_setting([Path(x) for x in dirs.split(",")])
    steps = {v[0].shape[1] for v in data.values()}
    if len(steps) != 1:
        raise SystemExit(f"the settings ran different numbers of steps: {sorted(steps)}")
    n_steps = steps.pop()

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    x = np.arange(1, n_steps + 1)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    lines = ["| setting | runs | " + " | ".join(f"step {s}" for s in x) + " |",
             "|---|---:|" + "---:|" * n_steps]
    for label, (hit, search, model) in data.items():
        ci = tj.metrics.rate_ci(hit, axis=0)
        l, = ax[0].plot(x, ci.value, "o-", label=label)
        ax[0].fill_between(x, ci.lo, ci.hi, color=l.get_color(), alpha=0.15)
        ax[1].plot(x, search.mean(0), "o-", color=l.get_color(), label=f"{label}: search")
        ax[1].plot(x, model.mean(0), "s--", color=l.get_color(), label=f"{label}: model")
        lines.append(f"| {label} | {hit.shape[0]} | " + " | ".join(
            f"{r:.2f} [{lo:.2f}, {hi:.2f}]; {s:.2f} / {m:.2f}"
            for r, lo, hi, s, m in zip(ci.value, ci.lo, ci.hi, search.mean(0), model.mean(0))) + " |")
    for axis in ax:
        axis.set_xticks(x)
    ax[0].set(xlabel="grasp", ylabel="top-1 recognition (95 % Wilson)", ylim=(0, 1.02))
    ax[1].set(xlabel="grasp", ylabel="share of runs missed", ylim=(0, 1.02))
    ax[0].legend(fontsize=8), ax[1].legend(fontsize=7)
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=120)
    md = "\n".join(lines + ["", "Each cell: top-1 [95 % Wilson]; share missed by search / by the model."]) + "\n"
    print(md)
    if a.md:
        a.md.write_text(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
