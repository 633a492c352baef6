"""Summaries of an experiment folder: ``runs.csv``, ``summary.json``, ``summary.md`` (with the
paper's numbers) and the figure; one table over a hydra sweep.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np

from ..files import write_atomic, write_json_atomic, write_text_atomic
from ..metrics import POSE_ERROR_CAP, confusion_matrix, explored_at_first_match, mean_ci, rate_ci
from .config import DEFAULT_FIT_STATISTIC, OpenSetConfig
from .records import FIT_COLUMNS, FIT_LABELS, RECORD_COLUMNS, read_manifest, read_records


def _steps_shown(n_steps: int) -> list[int]:
    return sorted({s for s in (1, 3, 5, 10, 15, 20, 30, 40, n_steps) if s <= n_steps})


def _db_label(exp: dict) -> str:
    """The database an experiment matched against: a subset, a folder, or both (mixed)."""
    if not exp.get("db_folder"):
        return exp["db"]
    return exp["db_folder"] if exp["db"] == "folder" else f"{exp['db']} + {exp['db_folder']}"


def open_set_threshold(exp: dict) -> tuple[float | None, str]:
    """The threshold (mm) above which an experiment's answers are "not in the database", and the
    fit statistic it is of (:class:`~.config.OpenSetConfig`, read from the folder's experiment.json)."""
    o = exp.get("open_set") or {}
    cfg = OpenSetConfig(threshold_mm=o.get("threshold_mm"), statistic=o.get("statistic", DEFAULT_FIT_STATISTIC))
    return cfg.threshold(exp["profile"]), cfg.statistic


def summarise(out_dir: str | os.PathLike, plot: bool = True) -> dict:
    """Write ``runs.csv``, ``summary.json``, ``summary.md`` and the figure of an experiment
    directory from its finished records; returns the summary."""
    out = Path(out_dir)
    exp = read_manifest(out / "experiment.json")["experiment"]
    rows = read_records(out)                   # every chunk read and checked before anything is written
    def write_runs(f):
        w = csv.DictWriter(f, RECORD_COLUMNS)
        w.writeheader()
        w.writerows(rows)

    write_atomic(out / "runs.csv", write_runs, mode="w")
    n_steps = exp["variants"][0]["run"]["n_steps"]
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["variant"], r["object"]), []).append(r)
    threshold, statistic = open_set_threshold(exp)
    column = FIT_COLUMNS[statistic]
    summary = {"name": exp["name"], "title": exp.get("title", ""), "n_steps": n_steps,
               "profile": exp["profile"], "db": _db_label(exp), "unknown_statistic": statistic,
               "unknown_threshold_mm": threshold,
               "groups": []}
    for v in [v["label"] for v in exp["variants"]]:
        for name in exp["objects"] + ["all"]:
            sel = [r for r in rows if r["variant"] == v and (name == "all" or r["object"] == name)]
            if not sel or (name == "all" and len(exp["objects"]) == 1):
                continue
            keys = sorted({(r["object"], int(r["run"])) for r in sel})
            idx = {k: i for i, k in enumerate(keys)}
            hit = np.zeros((len(keys), n_steps), bool)
            err = np.zeros((len(keys), n_steps))
            adds = np.zeros((len(keys), n_steps))
            ok = np.zeros((len(keys), n_steps), bool)
            s_true = np.full((len(keys), n_steps), np.nan)
            s_ans = np.full((len(keys), n_steps), np.nan)
            fit = np.full((len(keys), n_steps), np.nan)
            sec, sec_compile = [], []
            for r in sel:
                i, s = idx[(r["object"], int(r["run"]))], int(r["step"]) - 1
                hit[i, s] = r["correct"] == "1"
                if r.get("true_score", "") != "":
                    s_true[i, s], s_ans[i, s] = float(r["true_score"]), float(r["answer_score"])
                if r.get(column, "") != "":
                    fit[i, s] = float(r[column])
                if r["pose_error_mm"]:
                    ok[i, s] = True
                    err[i, s], adds[i, s] = float(r["pose_error_mm"]), float(r["adds_mm"])
                (sec_compile if r["includes_compile"] == "1" else sec).append(float(r["sec_per_run_step"]))
            cap_mm = (0.0, 1000 * POSE_ERROR_CAP)
            rate = rate_ci(hit, axis=0)
            pe, pa = mean_ci(err, ok, axis=0, bounds=cap_mm), mean_ci(adds, ok, axis=0, bounds=cap_mm)
            part = {}
            if sel[0].get("part_top5", "") != "":
                top5 = np.zeros((len(keys), n_steps), bool)
                expl = np.zeros((len(keys), n_steps))
                for r in sel:
                    i, s_ = idx[(r["object"], int(r["run"]))], int(r["step"]) - 1
                    top5[i, s_], expl[i, s_] = r["part_top5"] == "1", float(r["explored"])
                pr, ex = rate_ci(top5, axis=0), mean_ci(expl, np.ones_like(top5), axis=0, bounds=(0.0, 1.0))
                first_share, first_step = explored_at_first_match(top5, expl)
                fm = mean_ci(first_share, first_step > 0, bounds=(0.0, 1.0))
                part = {"part_rate": pr.value.tolist(), "part_rate_lo": pr.lo.tolist(),
                        "part_rate_hi": pr.hi.tolist(), "explored": ex.value.tolist(),
                        "explored_lo": ex.lo.tolist(), "explored_hi": ex.hi.tolist(),
                        # issue 24: how much of a true part had been explored when one was first matched
                        "explored_at_first_match": [float(fm.value), float(fm.lo), float(fm.hi)],
                        "runs_matched": int((first_step > 0).sum()),
                        "first_match_step": float(np.median(first_step[first_step > 0])) if (first_step > 0).any() else None}
            diag = {}
            if not np.isnan(s_true).any():
                # a wrong answer: search failure where the truth scores higher, else model failure
                search = ~hit & (s_true > s_ans)
                diag = {"search_failures": search.mean(0).tolist(),
                        "model_failures": (~hit & ~search).mean(0).tolist()}
            open_set = {}
            if not np.isnan(fit).any():
                # issue 25: the answer's fit residual, and the rate of "not in the database" answers
                med = np.median(fit, 0)
                open_set = {"unknown_fit_mm": [float(x) if np.isfinite(x) else None for x in med]}
                if threshold is not None:
                    u = rate_ci(fit > threshold, axis=0)
                    open_set.update(unknown_rate=u.value.tolist(), unknown_lo=u.lo.tolist(), unknown_hi=u.hi.tolist())
            reached = np.nonzero(rate.value >= 0.9)[0]
            summary["groups"].append({
                "variant": v, "object": name, "runs": len(keys),
                "rate": rate.value.tolist(), "rate_lo": rate.lo.tolist(), "rate_hi": rate.hi.tolist(),
                # the first step whose top-1 rate is at least 0.9 (None: not within the run)
                "steps_to_90": int(reached[0]) + 1 if reached.size else None,
                "pose_error_mm": pe.value.tolist(), "pose_error_lo": pe.lo.tolist(),
                "pose_error_hi": pe.hi.tolist(), "pose_error_n": pe.n.tolist(),
                "adds_mm": pa.value.tolist(), "adds_lo": pa.lo.tolist(), "adds_hi": pa.hi.tolist(),
                "sec_per_run_step": float(np.median(sec)) if sec else None,
                "sec_per_run_step_incl_compile": float(np.median(sec_compile)) if sec_compile else None,
                **part, **diag, **open_set})
    summary["confusion"] = _confusion(rows, exp, n_steps)
    write_json_atomic(out / "summary.json", summary)
    write_text_atomic(out / "summary.md", _summary_md(summary, exp))
    if plot and summary["groups"]:
        from ..viz import experiment_figure
        experiment_figure(summary, out / "figure.png")
        experiment_figure(summary, out / "figure.pdf")
        if summary["confusion"]:
            from ..viz import confusion_figure
            confusion_figure(summary, out / "confusion.png")
        if len({g["variant"] for g in summary["groups"]}) > 1:
            from ..viz import variants_figure
            variants_figure(summary, out / "variants.png")
        if any("part_rate" in g for g in summary["groups"]):
            from ..viz import parts_figure
            parts_figure(summary, out / "parts_figure.png")
            parts_figure(summary, out / "parts_figure.pdf")
    return summary


def _confusion(rows: list[dict], exp: dict, n_steps: int) -> list[dict]:
    """Per variant, the confusion matrix of the last step (:func:`~tactile_jax.metrics.confusion_matrix`):
    rows the explored objects, columns the answers given (explored objects first, then any other
    database object answered, then "no answer")."""
    out = []
    for v in [v["label"] for v in exp["variants"]]:
        last = [r for r in rows if r["variant"] == v and int(r["step"]) == n_steps]
        if not last:
            continue
        others = sorted({r["answer"] for r in last if r["answer"] and r["answer"] not in exp["objects"]})
        labels = list(exp["objects"]) + others
        ids = {n: i for i, n in enumerate(labels)}
        counts = confusion_matrix([ids[r["object"]] for r in last],
                                  [ids[r["answer"]] if r["answer"] else -1 for r in last], len(labels))
        out.append({"variant": v, "step": n_steps, "objects": list(exp["objects"]),
                    "answers": labels + ["no answer"], "counts": counts[: len(exp["objects"])].tolist()})
    return out


def _summary_md(summary: dict, exp: dict) -> str:
    steps = _steps_shown(summary["n_steps"])
    lines = [f"# {summary['name']}: {summary['title']}".rstrip(": "), "",
             f"{summary['db']} database, {summary['profile']} profile, "
             f"{exp['n_runs']} runs per object and variant, {summary['n_steps']} steps.", "",
             "Recognition rate (top-1) [95 % Wilson interval], then the pose error in mm (§6.1.3, "
             "mean over the runs that recognised the object) / ADD-S, per exploration step. "
             "s / run-step: the median wall time per run and step, compilation excluded.", "",
             "| variant | object | runs | " + " | ".join(f"step {s}" for s in steps) + " | s / run-step |",
             "|---|---|---:|" + "---:|" * len(steps) + "---:|"]
    for g in summary["groups"]:
        cells = []
        for s in steps:
            i = s - 1
            e = (f", {g['pose_error_mm'][i]:.1f} / {g['adds_mm'][i]:.1f} mm" if g["pose_error_n"][i]
                 else "")
            cells.append(f"{g['rate'][i]:.2f} [{g['rate_lo'][i]:.2f}, {g['rate_hi'][i]:.2f}]{e}")
        if g["sec_per_run_step"] is not None:
            tail = f" | {g['sec_per_run_step']:.3g} |"
        elif g["sec_per_run_step_incl_compile"] is not None:     # only a compiling chunk ran
            tail = f" | {g['sec_per_run_step_incl_compile']:.3g} (incl. compile) |"
        else:
            tail = " | |"
        lines.append(f"| {g['variant']} | {g['object']} | {g['runs']} | " + " | ".join(cells) + tail)
    variants = list(dict.fromkeys(g["variant"] for g in summary["groups"]))
    if len(variants) > 1:            # comparing settings: how soon each one recognises
        names = list(dict.fromkeys(g["object"] for g in summary["groups"]))
        at = {(g["variant"], g["object"]): g.get("steps_to_90") for g in summary["groups"]}
        lines += ["", f"Steps to 0.9 top-1 recognition (— : not within {summary['n_steps']} steps).", "",
                  "| variant | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
        for v in variants:
            lines.append(f"| {v} | " + " | ".join("—" if at.get((v, n)) is None else str(at[(v, n)])
                                                  for n in names) + " |")
    if any("part_rate" in g for g in summary["groups"]):
        lines += ["", "Recognition by parts: a correct part (one of the true object's, as §6.2.2 counts it; "
                  "the records' npz also holds part_top5_placed, which requires its pose too) among the "
                  "top five of the largest region [95 % Wilson interval] / the share of a true part explored, per step (Fig. 19).", "",
                  "| variant | object | " + " | ".join(f"step {s}" for s in steps) + " |",
                  "|---|---|" + "---:|" * len(steps)]
        for g in summary["groups"]:
            if "part_rate" in g:
                lines.append(f"| {g['variant']} | {g['object']} | " + " | ".join(
                    f"{g['part_rate'][s - 1]:.2f} [{g['part_rate_lo'][s - 1]:.2f}, {g['part_rate_hi'][s - 1]:.2f}]"
                    f" / {g['explored'][s - 1]:.2f}" for s in steps) + " |")
        lines += ["", "When a correct part was first among the top five (per run): the share of that true part "
                  "explored then [95 % interval over the runs that matched], and the median step.", "",
                  "| variant | object | runs matched | explored at first match | median step |",
                  "|---|---|---:|---:|---:|"]
        for g in summary["groups"]:
            if "explored_at_first_match" in g:
                m, lo, hi = g["explored_at_first_match"]
                cell = f"{m:.2f} [{lo:.2f}, {hi:.2f}]" if g["runs_matched"] else "—"
                step = f"{g['first_match_step']:g}" if g["first_match_step"] is not None else "—"
                lines.append(f"| {g['variant']} | {g['object']} | {g['runs_matched']} of {g['runs']} | {cell} | {step} |")
    diag = [g for g in summary["groups"] if "search_failures" in g]
    if diag:
        lines += ["", "Why runs miss (tactile_jax.estimation.diagnosis): the share of runs whose answer is "
                  "wrong although the true object at its true pose, polished by ICP, scores higher under "
                  "eq. 6 × eq. 10 (for recognition by parts, the verification's weight, `object_score`; "
                  "a **search** failure: never proposed, or lost in resampling) / wrong "
                  "because the answer scores at least as high (a **model** failure: the data fit it as well).", "",
                  "| variant | object | " + " | ".join(f"step {s}" for s in steps) + " |",
                  "|---|---|" + "---:|" * len(steps)]
        for g in diag:
            lines.append(f"| {g['variant']} | {g['object']} | " + " | ".join(
                f"{g['search_failures'][s - 1]:.2f} / {g['model_failures'][s - 1]:.2f}" for s in steps) + " |")
    known = [g for g in summary["groups"] if "unknown_fit_mm" in g]
    if known:
        t = summary.get("unknown_threshold_mm")
        stat = FIT_LABELS[summary.get("unknown_statistic", "rms")]
        lines += ["", f"Not in the database? The answer's fit (the {stat} distance of the contacts to the "
                  "answer's surface, mm; median over the runs)"
                  + (f", then the rate of answers called unknown (fit over {t:g} mm) "
                     "[95 % Wilson interval]. A run whose object is in the database should not be called "
                     "unknown; one whose object is left out of it, or was never in it, should."
                     if t is not None else "; no threshold is set for this profile (experiment.open_set.threshold_mm)")
                  + ".", "",
                  "| variant | object | " + " | ".join(f"step {s}" for s in steps) + " |",
                  "|---|---|" + "---:|" * len(steps)]
        for g in known:
            def cell(i):
                f = "—" if g["unknown_fit_mm"][i] is None else f"{g['unknown_fit_mm'][i]:.1f}"
                if "unknown_rate" not in g:
                    return f
                return f"{f} mm: {g['unknown_rate'][i]:.2f} [{g['unknown_lo'][i]:.2f}, {g['unknown_hi'][i]:.2f}]"
            lines.append(f"| {g['variant']} | {g['object']} | " + " | ".join(cell(s - 1) for s in steps) + " |")
    for c in summary.get("confusion", []):
        cols = [j for j, n in enumerate(c["answers"]) if any(row[j] for row in c["counts"])]
        lines += ["", f"Confusion at step {c['step']} ({c['variant']}): true object (rows) against the answer "
                  "(columns; answers no run gave are left out).", "",
                  "| true \\ answer | " + " | ".join(c["answers"][j] for j in cols) + " |",
                  "|---|" + "---:|" * len(cols)]
        for name, row in zip(c["objects"], c["counts"]):
            lines.append(f"| {name} | " + " | ".join(str(row[j]) for j in cols) + " |")
    if exp.get("paper"):
        lines += ["", "## The paper reports", ""] + [f"- {p}" for p in exp["paper"]]
    return "\n".join(lines) + "\n"


def combine_summaries(sweep_dir: str | os.PathLike, out: str | os.PathLike | None = None) -> str:
    """One Markdown table over the jobs of a hydra multirun directory: each job's overrides with
    its recognition rate at the last step (per group). Written to ``sweep_dir/sweep.md`` and
    ``sweep.csv``; returns the Markdown."""
    sweep = Path(sweep_dir)
    rows = []
    for sj in sorted(sweep.glob("**/summary.json")):
        s = json.loads(sj.read_text())
        job = sj.parent
        ov = job / ".hydra" / "overrides.yaml"
        overrides = ""
        if ov.exists():
            overrides = " ".join(x.strip("- \n") for x in ov.read_text().splitlines() if x.strip())
        for g in s["groups"]:
            last = s["n_steps"] - 1
            rows.append({"job": str(job.relative_to(sweep)), "overrides": overrides, "variant": g["variant"],
                         "object": g["object"], "runs": g["runs"], "steps": s["n_steps"],
                         "rate_last": g["rate"][last], "rate_lo": g["rate_lo"][last],
                         "rate_hi": g["rate_hi"][last],
                         "pose_error_mm_last": g["pose_error_mm"][last] if g["pose_error_n"][last] else None})
    with open(sweep / "sweep.csv", "w", newline="") as f:
        w = csv.DictWriter(f, list(rows[0]) if rows else ["job"])
        w.writeheader()
        w.writerows(rows)
    md = ["| overrides | variant | object | runs | rate at last step | pose error (mm) |",
          "|---|---|---|---:|---:|---:|"]
    for r in rows:
        pe = f"{r['pose_error_mm_last']:.1f}" if r["pose_error_mm_last"] is not None else ""
        md.append(f"| {r['overrides'] or '(defaults)'} | {r['variant']} | {r['object']} | {r['runs']} | "
                  f"{r['rate_last']:.2f} [{r['rate_lo']:.2f}, {r['rate_hi']:.2f}] | {pe} |")
    text = "\n".join(md) + "\n"
    write_text_atomic(Path(out) if out else sweep / "sweep.md", text)
    return text
