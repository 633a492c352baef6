"""One table of the paper's reported results next to ours, for every figure run found.

    python experiments/paper_table.py outputs/medium [--out experiments/results/paper_vs_ours.md]

Reads ``<dir>/<fig>/summary.json`` and ``experiment.json`` (as written by ``python -m
experiments.run experiment=<fig> hydra.run.dir=<dir>/<fig>``) for each figure present. The paper's
numbers are read off its figures and text (§6); each row compares them with ours at the paper's
step, or at our last step when our runs are shorter (the row says so). "all" pools the figure's
objects; "worst" is its lowest object. Rates carry their 95 % Wilson interval. The pose error is
§6.1.3's (mean distance of corresponding points, capped at 4 cm), then the symmetry-aware ADD-S,
over the runs that recognised the object; for a symmetric object (sphere, nut, cylinders) only
ADD-S is meaningful, since every rotation about the symmetry fits the contacts equally.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

# figure -> [(variant substring, quantity, paper step, paper value as text, lower bound or None)]
# quantity: "rate" (top-1 recognition), "part_rate" (top-5 part recognition), "explored"
PAPER = {
    "fig13": [("case a", "rate", 40, "moderate, unstable", None),
              ("case d", "rate", 40, "moderate, unstable (best of a-d)", None)],
    "fig14": [("BRICPPF", "rate", 20, "≈ 0.9; error < 5 mm", 0.9),
              ("Batch RANSAC", "rate", 20, "< half of BRICPPF's; error ≈ 10 mm", None)],
    "fig15": [("", "rate", 20, "0.8-1.0 (15-20 steps); error < 10 mm", 0.8)],
    "fig16": [("", "rate", 5, "0.8-1.0 after 5 steps; error < 10 mm", 0.8)],
    "fig17": [("", "rate", 7, "0.8-1.0 after 5-7 steps; error < 10 mm", 0.8)],
    "fig18": [("", "rate", 3, "0.8-1.0 after 3 steps; error < 5 mm", 0.8)],
    "fig19": [("", "part_rate", 8, "≈ 0.8 (top 5) after 8 steps", 0.8),
              ("", "explored", 8, "≈ 0.4 of the part after 8 steps", 0.4)],
    "fig20": [("", "rate", 20, "0.8-1.0 (15-20 steps); error < 10 mm", 0.8)],
}


def _at(g: dict, key: str, step: int):
    v = g.get(key)
    return None if v is None else v[step - 1]


def rows_for(fig_dir: Path) -> list[list[str]]:
    s = json.loads((fig_dir / "summary.json").read_text())
    e = json.loads((fig_dir / "experiment.json").read_text())["experiment"]
    fig, n_steps = s["name"], s["n_steps"]
    setting = f"{e['profile']}, {e['db']}, {e['n_runs']} runs × {n_steps} steps"
    out = []
    for sub, q, step, paper, lower in PAPER.get(fig, []):
        groups = [g for g in s["groups"] if sub in g["variant"]]
        for variant in dict.fromkeys(g["variant"] for g in groups):
            gs = [g for g in groups if g["variant"] == variant]
            # the pooled group; a one-object figure has only its object's
            allg = next((g for g in gs if g["object"] == "all"), gs[0])
            st = min(step, n_steps)
            v = _at(allg, q, st)
            if q in ("rate", "part_rate"):
                ours = f"{v:.2f} [{_at(allg, q + '_lo', st):.2f}, {_at(allg, q + '_hi', st):.2f}]"
            else:
                ours = f"{v:.2f}"
            per_obj = [(g["object"], _at(g, q, st)) for g in gs if g["object"] != "all"]
            worst = min(per_obj, key=lambda t: t[1]) if per_obj else ("—", float("nan"))
            err = _at(allg, "pose_error_mm", st) if q == "rate" else None
            n_err = _at(allg, "pose_error_n", st) if q == "rate" else None
            adds = _at(allg, "adds_mm", st) if q == "rate" else None
            err_s = f"{err:.1f} / {adds:.1f} mm (n={n_err})" if n_err else "—"
            verdict = "—" if lower is None else ("meets" if v >= lower else "below")
            step_s = str(st) if st == step else f"{st} (paper: {step})"
            out.append([fig, variant, setting, q, step_s, paper, ours, f"{worst[0]} {worst[1]:.2f}",
                        err_s, verdict])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dirs", nargs="+", help="folders holding <fig>/summary.json, or figure folders")
    ap.add_argument("--out", default=None, help="also append the table to this markdown file")
    a = ap.parse_args()
    figs = []
    for d in map(Path, a.dirs):
        figs += [d] if (d / "summary.json").exists() else sorted(p.parent for p in d.glob("*/summary.json"))
    if not figs:
        raise SystemExit(f"paper_table: no summary.json under {', '.join(a.dirs)}")
    head = ["figure", "variant", "our setting", "quantity", "step", "paper", "ours (all objects)",
            "worst object", "our pose error §6.1.3 / ADD-S", "vs paper's bound"]
    rows = [r for f in figs for r in rows_for(f)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    text = "\n".join(lines)
    print(text)
    if a.out:
        with open(a.out, "a") as f:
            f.write("\n" + text + "\n")


if __name__ == "__main__":
    main()
