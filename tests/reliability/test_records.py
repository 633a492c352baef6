"""Records are self-checking (issue 22, case 3): a damaged chunk is a RecordError naming the file,
read_records never returns its rows, and experiment.json damaged is an error naming it. The
recompute-after-damage path on a real experiment is in tests/test_experiment.py (it needs the
tiny experiment's program); these build record files by hand, with no compiled program."""

import csv
import json

import numpy as np
import pytest

import tactile_jax as tj
from tactile_jax.experiment import RECORD_COLUMNS

N_STEPS = 2


def _chunk(folder, stem, runs, columns=RECORD_COLUMNS):
    rec = folder / "records"
    rec.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(rec / f"{stem}.npz", runs=np.asarray(runs), obj=np.zeros((len(runs), N_STEPS), int))
    with open(rec / f"{stem}.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in runs:
            for s in range(1, N_STEPS + 1):
                w.writerow(["v", "mug", r, s, "mug", 1, "1.0", "0.5", 10, 1, "0.1", 0, "", "", "-3.5", "-4.25", "1.5", "2.5", "4.0", "1.2"]
                           [: len(columns)])
    return rec / f"{stem}.csv"


def test_records_written_before_the_diagnosis_are_read(tmp_path):
    """A folder of results from before the diagnosis columns (true_score, answer_score) existed
    still reads, resumes and summarises: the two columns come back empty."""
    from tactile_jax.experiment.records import RECORD_COLUMNS_BEFORE_DIAGNOSIS
    (tmp_path / "experiment.json").write_text(json.dumps(
        {"format": 1, "experiment": {"variants": [{"run": {"n_steps": N_STEPS}}]}}))
    _chunk(tmp_path, "v__mug__00000-00001", [0, 1], RECORD_COLUMNS_BEFORE_DIAGNOSIS)
    _chunk(tmp_path, "v__mug__00002-00003", [2, 3])
    rows = tj.read_records(tmp_path)
    assert len(rows) == 4 * N_STEPS and all(tuple(r) == RECORD_COLUMNS for r in rows)
    assert {r["true_score"] for r in rows[: 2 * N_STEPS]} == {""}
    assert {r["true_score"] for r in rows[2 * N_STEPS:]} == {"-3.5"}


@pytest.mark.parametrize("before, new_column, new_value, kept_column, kept_value", [
    ("RECORD_COLUMNS_BEFORE_OPEN_SET", "fit_mm", "1.5", "true_score", "-3.5"),
    ("RECORD_COLUMNS_BEFORE_WRIST_FIT", "fit_wrist_mm", "1.2", "fit_max_mm", "4.0"),
], ids=["open_set_residual", "wrist_corrected_fit"])
def test_records_written_before_a_fit_column_are_read(tmp_path, before, new_column, new_value, kept_column,
                                                      kept_value):
    """Records from before a fit column (the open-set residual fit_mm, the wrist-corrected fit
    fit_wrist_mm) read with it empty; the columns they have are kept."""
    from tactile_jax.experiment import records
    (tmp_path / "experiment.json").write_text(json.dumps(
        {"format": 1, "experiment": {"variants": [{"run": {"n_steps": N_STEPS}}]}}))
    _chunk(tmp_path, "v__mug__00000-00001", [0, 1], getattr(records, before))
    _chunk(tmp_path, "v__mug__00002-00003", [2, 3])
    rows = tj.read_records(tmp_path)
    assert all(tuple(r) == RECORD_COLUMNS for r in rows)
    assert {r[new_column] for r in rows[: 2 * N_STEPS]} == {""} and {r[kept_column] for r in rows} == {kept_value}
    assert {r[new_column] for r in rows[2 * N_STEPS:]} == {new_value}


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "experiment.json").write_text(json.dumps(
        {"format": 1, "experiment": {"variants": [{"run": {"n_steps": N_STEPS}}]}}))
    _chunk(tmp_path, "v__mug__00000-00001", [0, 1])
    return tmp_path


def _cut(p):
    p.write_bytes(p.read_bytes()[:60])


def _random(p):
    p.write_bytes(np.random.default_rng(0).bytes(400))


def _drop_row(p):
    p.write_text("".join(p.read_text().splitlines(keepends=True)[:-1]))


def _other_runs(p):
    np.savez_compressed(p.with_suffix(".npz"), runs=np.asarray([0, 7]))


def _npz_random(p):
    _random(p.with_suffix(".npz"))


def _npz_missing(p):
    p.with_suffix(".npz").unlink()


DAMAGE = [  # (case, damage, message)
    ("a records CSV cut short (was: counted as done, then a TypeError in summarise)", _cut, "damaged"),
    ("a records CSV of random bytes (was: a raw UnicodeDecodeError)", _random, "not UTF-8|damaged"),
    ("a run's last step missing", _drop_row, "steps 1-2"),
    ("the npz of other runs", _other_runs, "not those of"),
    ("a records npz of random bytes (was: never detected)", _npz_random, r"npz: damaged"),
    ("the npz missing", _npz_missing, "missing"),
]


@pytest.mark.parametrize("case,damage,message", DAMAGE, ids=[d[0] for d in DAMAGE])
def test_a_damaged_chunk_is_an_error_naming_it(folder, case, damage, message):
    assert len(tj.read_records(folder)) == 2 * N_STEPS
    p = next((folder / "records").glob("*.csv"))
    damage(p)
    with pytest.raises(tj.RecordError, match=message) as e:
        tj.read_records(folder)
    assert "v__mug__00000-00001" in str(e.value)


def test_summarise_writes_nothing_when_a_chunk_is_damaged(folder):
    (folder / "runs.csv").write_text("good rows\n")
    _cut(next((folder / "records").glob("*.csv")))
    with pytest.raises(tj.RecordError):
        tj.summarise(folder, plot=False)
    assert (folder / "runs.csv").read_text() == "good rows\n"          # not overwritten


@pytest.mark.parametrize("text", ['{"format": 1, "experi', "\xff\xfe garbage", '{"format": 1}'])
def test_a_damaged_experiment_json_is_an_error_naming_it(folder, text):
    (folder / "experiment.json").write_bytes(text.encode("latin-1"))
    with pytest.raises(tj.RecordError, match="experiment.json: damaged"):
        tj.read_records(folder)


def test_db_folder_left_unset_is_a_config_error():
    """Issue 22, case 6: ``db=folder`` without ``db.folder`` loaded a folder named ``???``."""
    cfg = {"db": {"objects": None, "folder": "???"}, "experiment": {"name": "x", "objects": ["a"]}}
    with pytest.raises(tj.ConfigError, match="db.folder=/path/to/meshes"):
        tj.experiment_from_config(cfg)


def test_a_failed_run_does_not_claim_its_folder(tmp_path):
    """Issue 22, case 6: after a run that failed before its first chunk (here: a db.folder that
    does not exist), a rerun with another configuration on the same folder was refused as
    "results of another configuration". Now it gets the real error again; only finished chunks
    protect a folder."""
    def exp(name):
        return tj.experiment_from_config({"db": {"folder": str(tmp_path / "no-such-meshes")},
                                          "experiment": {"name": name, "objects": ["mug"]}})
    out = tmp_path / "out"
    for name in ("first", "corrected"):
        with pytest.raises(Exception) as e:
            tj.run_experiment(exp(name), out, progress=False)
        assert "another configuration" not in str(e.value) and "no-such-meshes" in str(e.value)
    assert json.loads((out / "experiment.json").read_text())["experiment"]["name"] == "corrected"
    _chunk(out, "v__mug__00000-00001", [0, 1])
    with pytest.raises(tj.ConfigError, match="another configuration"):
        tj.run_experiment(exp("third"), out, progress=False)


def test_a_second_process_on_the_same_folder_is_refused_at_once(tmp_path):
    """Issue 22, case 9: two identical commands on one folder both computed everything. Now the
    second is refused before any work (here the database is never loaded: its folder does not
    exist, which would be the error otherwise), naming the first one's pid; once the first is
    gone (even killed: the lock is the OS's), the folder is free."""
    import signal
    import subprocess
    import sys
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\nfrom tactile_jax.files import folder_lock\n"
                               "with folder_lock(sys.argv[1]):\n    print('held', flush=True)\n    time.sleep(120)",
                               str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        exp = tj.experiment_from_config({"db": {"folder": str(tmp_path / "no-such-meshes")},
                                         "experiment": {"name": "x", "objects": ["mug"]}})
        with pytest.raises(tj.FolderBusy, match=rf"another process \(pid {holder.pid}\) is running experiment 'x'"):
            tj.run_experiment(exp, out, progress=False)
        assert not (out / "experiment.json").exists()                 # nothing was claimed
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    with pytest.raises(Exception, match="no-such-meshes"):             # free again: the real error
        tj.run_experiment(exp, out, progress=False)
