"""The records of an experiment folder: ``experiment.json`` (the configuration the folder belongs
to), one checked CSV + NPZ pair per finished chunk of runs, and damaged chunks set aside.
"""

from __future__ import annotations

import csv
import json
import os
import time
from pathlib import Path

import numpy as np

from ..config import ConfigError, to_dict
from ..files import write_json_atomic
from ..objects.meshio import LoadOptions
from ..estimation.diagnosis import FIT_STATISTICS
from .config import ExperimentConfig, OpenSetConfig


RECORD_COLUMNS = ("variant", "object", "run", "step", "answer", "correct", "pose_error_mm",
                  "adds_mm", "cloud_size", "contact", "sec_per_run_step", "includes_compile",
                  "part_top5", "explored", "true_score", "answer_score", "fit_mm", "fit_p90_mm", "fit_max_mm",
                  "fit_wrist_mm")
#: the columns of records written before the diagnosis (true_score, answer_score) and before the
#: open-set fit statistics (fit_mm, fit_p90_mm, fit_max_mm) existed: they are read (the missing
#: ones left empty), so that a folder of older results resumes and summarises; likewise before the
#: wrist-corrected fit (fit_wrist_mm)
RECORD_COLUMNS_BEFORE_DIAGNOSIS = RECORD_COLUMNS[:-6]
RECORD_COLUMNS_BEFORE_OPEN_SET = RECORD_COLUMNS[:-4]
RECORD_COLUMNS_BEFORE_WRIST_FIT = RECORD_COLUMNS[:-1]
#: the record column of each fit statistic (:data:`~tactile_jax.estimation.FIT_STATISTICS`)
FIT_COLUMNS = dict(zip(FIT_STATISTICS, RECORD_COLUMNS[-4:]))
#: how summaries and tables name each fit statistic
FIT_LABELS = {"rms": "RMS", "p90": "90th percentile", "max": "largest", "rms_wrist": "wrist-corrected RMS"}


def slug(s: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in s)


def _manifest(exp: ExperimentConfig) -> dict:
    d = to_dict(exp)
    d.pop("db_jobs", None)             # how the database is built, not what it is: no part of the identity
    d.pop("db_shard", None)            # nor where it is held
    if not d.get("sensor"):
        d.pop("sensor", None)          # as written before sensor overrides existed: those resume
    for k in ("min_size", "max_size"):  # likewise for the size limits of user meshes, at their defaults
        if d.get("db_load", {}).get(k) == getattr(LoadOptions, k):
            d["db_load"].pop(k)
    # and for the free-space options of issue 23 at their defaults (off): folders written before
    # them resume
    # and for the open-set protocol (issue 25) at its defaults
    if d.get("open_set") == to_dict(OpenSetConfig()):
        d.pop("open_set")
    for v in d.get("variants", []):
        if v.get("leave_out") is False:
            v.pop("leave_out")
        run = v.get("run", {})
        fusion, est = run.get("fusion") or {}, run.get("bricppf") or {}
        if fusion.get("approach_free") is False and fusion.get("approach_backoff") == 0.01:
            fusion.pop("approach_free"), fusion.pop("approach_backoff")
        if fusion.get("free_clearance") is False:
            fusion.pop("free_clearance")
        if est.get("free_clearance") is False:        # where that option lived at first
            est.pop("free_clearance")
        if est.get("free_inside") is False and est.get("inside_margin") == 0.01:
            est.pop("free_inside"), est.pop("inside_margin")
        if est.get("wrist_icp") is False:
            est.pop("wrist_icp")                                                  # (issue 23)
        if est.get("rescore_top") == 0:
            est.pop("rescore_top")                                                # (issue 23)
        if est.get("wrist_correction") is False and (est.get("wrist_sigma"), est.get("point_sigma")) == (0.005, 0.0013):
            est.pop("wrist_correction"), est.pop("wrist_sigma"), est.pop("point_sigma")   # (issue 23)
        # and for part fitting's count-bias corrections of issue 24 at their defaults (0)
        fit = (run.get("recognition") or {}).get("fitting") or {}
        for k in ("balance", "distinct_weight"):
            if fit.get(k) == 0.0:
                fit.pop(k)
        if run.get("finish_part") is False:           # and exploration.finish_part off (issue 24)
            run.pop("finish_part")
        _pop_default(run, "blocked_selection", False)  # and the padded per-object selection (issue 25),
        _pop_default(run, "blocked_selection", None)   # or the choice by backend: the same rows either way
        _pop_default(run, "argmin_quota", 4)           # and the selection by argmin passes: the same rows
        _pop_default(run, "argmin_quota", 0)           # as a sort's (issue 25)
        _pop_default(run, "icp_contacts", 0)           # and ICP on every evaluation contact (issue 25)
        _pop_default(run, "focus_share", 0.0)          # and registrations from every object (issue 25)
        _pop_default(run, "shortlist_scope", "triplet")   # and each triplet's own shortlist (issue 25)
        if est.get("transfer_top") == 0 and est.get("transfer_k") == 8:   # and no lent poses (issue 25)
            est.pop("transfer_top"), est.pop("transfer_k")
        if est.get("contact_surfel") is False and est.get("surfel_radius") == 0.001:   # and eq. 5 on the field
            est.pop("contact_surfel"), est.pop("surfel_radius")
        if (est.get("ransac") or {}).get("object_shortlist") == 0:    # and no object shortlist (issue 25)
            est["ransac"].pop("object_shortlist")
        if (est.get("ransac") or {}).get("geometric_registrations") == 0:   # and the paper's registration (issue 23)
            est["ransac"].pop("geometric_registrations")
        if (est.get("ransac") or {}).get("features_within_grasp") is False:   # and features from the whole cloud
            est["ransac"].pop("features_within_grasp")
        if (est.get("ransac") or {}).get("triplets_within_grasp") is False:   # and triplets from the whole cloud
            est["ransac"].pop("triplets_within_grasp")
        if fusion.get("grasp_ids") is False:          # and no grasp ids in the cloud (issue 23)
            fusion.pop("grasp_ids")
        if run.get("strategy") != "info_gain":        # next-best touch's settings, read by it alone (issue 26)
            run.pop("info_gain", None)
        else:
            ig = run.get("info_gain") or {}
            if ig.get("contact_bonus") == 0.0:             # and the pure gain
                ig.pop("contact_bonus")
            if ig.get("anchored") == 0 and ig.get("anchor_distance") == 0.02:   # and no anchored candidates
                ig.pop("anchored"), ig.pop("anchor_distance")
    return {"format": 1, "experiment": d}


def _pop_default(d, key: str, default) -> None:
    """``key`` removed wherever it holds ``default`` (the same type and value) in the nested dicts
    of ``d``: an option that every estimator of a variant carries (Batch RANSAC's, or BRICPPF's,
    also inside recognition by parts), at its default, so that folders written before it resume."""
    if isinstance(d, dict):
        if key in d and type(d[key]) is type(default) and d[key] == default:   # 0 is not False
            d.pop(key)
        for v in d.values():
            _pop_default(v, key, default)


class RecordError(RuntimeError):
    """A damaged file of an experiment directory; the message names it and says what to do."""


def read_manifest(path: Path) -> dict:
    """experiment.json, checked: a damaged one is a RecordError naming it (not a raw traceback)."""
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
        d["experiment"]["variants"][0]["run"]["n_steps"]
        return d
    except (UnicodeDecodeError, json.JSONDecodeError, KeyError, IndexError, TypeError) as e:
        raise RecordError(f"{path}: damaged ({type(e).__name__}: {e}); it records the configuration "
                          "of this folder's results: restore it, or use another output directory "
                          "(hydra.run.dir=...)") from None


def claim_out_dir(out: Path, exp: ExperimentConfig) -> None:
    """Claim ``out`` for ``exp``, or refuse it when it holds results of another configuration. A
    folder whose experiment.json names another configuration but that holds no finished chunk
    (a run that failed before its first one) is claimed anew: there is nothing to protect."""
    path = out / "experiment.json"
    want = _manifest(exp)
    if path.exists() and any((out / "records").glob("*.csv")):
        have, b = read_manifest(path), json.loads(json.dumps(want))
        if have != b:
            a, b = have.get("experiment", {}), b["experiment"]
            diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
            raise ConfigError(f"{out}: holds results of another configuration (differs in {diff}); "
                              "use another output directory (hydra.run.dir=...)")
        return
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, want)


def read_chunk(csv_path: str | os.PathLike, n_steps: int | None = None) -> list[dict]:
    """The rows of one finished chunk (``records/<stem>.csv``), checked against its arrays
    (``<stem>.npz``): UTF-8 text with the header ``RECORD_COLUMNS``, every row complete, the
    runs of the two files the same, and each run's steps 1..n_steps once each; the npz must load
    in full (zip's CRC catches damaged bytes). Anything else is a :class:`RecordError` naming the
    file."""
    p = Path(csv_path)
    npz = p.with_suffix(".npz")
    try:
        with open(p, encoding="utf-8", newline="") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            header = tuple(reader.fieldnames or ())
    except UnicodeDecodeError as e:
        raise RecordError(f"{p}: damaged: not a records file (not UTF-8 text: {e.reason})") from None
    except csv.Error as e:
        raise RecordError(f"{p}: damaged: {e}") from None
    if header not in (RECORD_COLUMNS, RECORD_COLUMNS_BEFORE_WRIST_FIT, RECORD_COLUMNS_BEFORE_OPEN_SET,
                      RECORD_COLUMNS_BEFORE_DIAGNOSIS):
        raise RecordError(f"{p}: damaged: its header is not the records' columns")
    for i, r in enumerate(rows):
        if None in r or any(v is None for v in r.values()):
            n = sum(v is not None for k, v in r.items() if k is not None) + len(r.get(None) or ())
            raise RecordError(f"{p}: damaged: row {i + 2} has {n} fields, not "
                              f"{len(header)} (a cut or overwritten file)")
        for k in RECORD_COLUMNS[len(header):]:
            r[k] = ""
    try:
        with np.load(npz) as z:
            arrays = {k: z[k] for k in z.files}
        runs = {int(x) for x in arrays["runs"]}
    except FileNotFoundError:
        raise RecordError(f"{p}: its arrays {npz.name} are missing") from None
    except Exception as e:                    # zipfile.BadZipFile, a CRC error, a missing key, ...
        raise RecordError(f"{npz}: damaged ({type(e).__name__}: {e})") from None
    try:
        steps: dict[tuple[str, int], list[int]] = {}     # per (object, run): a chunk may hold several objects
        for r in rows:
            steps.setdefault((r["object"], int(r["run"])), []).append(int(r["step"]))
    except ValueError as e:
        raise RecordError(f"{p}: damaged: {e}") from None
    if {k[1] for k in steps} != runs or len(steps) != len(arrays["runs"]):
        raise RecordError(f"{p}: damaged: its runs {sorted(k[1] for k in steps)} are not those of {npz.name} "
                          f"{sorted(int(x) for x in arrays['runs'])}")
    want = list(range(1, (n_steps or max(max(s) for s in steps.values())) + 1)) if steps else []
    bad = [k for k, s in steps.items() if sorted(s) != want]
    if bad:
        raise RecordError(f"{p}: damaged: run {bad[0][1]} of {bad[0][0]} does not have steps 1-{len(want)} once each")
    return rows


def _n_steps(out: Path) -> int | None:
    path = out / "experiment.json"
    return read_manifest(path)["experiment"]["variants"][0]["run"]["n_steps"] if path.exists() else None


def read_records(out_dir: str | os.PathLike) -> list[dict]:
    """All finished records of an experiment directory (rows of ``RECORD_COLUMNS``), each chunk
    checked by :func:`read_chunk`: a damaged one is a :class:`RecordError` naming it
    (``run_experiment`` moves damaged chunks aside and computes them again)."""
    out = Path(out_dir)
    n_steps = _n_steps(out)
    rows = []
    for p in sorted((out / "records").glob("*.csv")):
        rows.extend(read_chunk(p, n_steps))
    return rows


def read_records_setting_aside_damaged(out: Path, n_steps: int) -> tuple[list[dict], list[str]]:
    """The rows of every sound chunk, as :func:`read_records`, in one pass; every damaged chunk
    (csv and npz) is moved to ``records/damaged/`` instead, so that its runs are computed again
    and nothing is deleted. Returns the rows and the messages, one per damaged chunk."""
    rows, said = [], []
    for p in sorted((out / "records").glob("*.csv")):
        try:
            rows.extend(read_chunk(p, n_steps))
        except RecordError as e:
            aside = out / "records" / "damaged"
            aside.mkdir(exist_ok=True)
            stamp = time.strftime("%Y%m%dT%H%M%S")
            for q in (p, p.with_suffix(".npz")):
                if q.exists():
                    os.replace(q, aside / f"{q.name}.{stamp}")
            said.append(f"{e}; moved to {aside.relative_to(out)}/, its runs are computed again")
    return rows, said
