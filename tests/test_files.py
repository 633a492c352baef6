"""Atomic writes (tactile_jax.files): a reader sees the old file or the new one, and a failed or
interrupted write leaves the old file and no temporary file."""

import csv

import numpy as np
import pytest

from tactile_jax.files import write_atomic, write_json_atomic, write_text_atomic


def test_a_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    p = tmp_path / "a.npz"
    write_atomic(p, lambda f: np.savez(f, x=np.arange(3)))
    write_atomic(p, lambda f: np.savez(f, x=np.arange(5)))
    np.testing.assert_array_equal(np.load(p)["x"], np.arange(5))
    write_text_atomic(tmp_path / "s.md", "é\n")
    assert (tmp_path / "s.md").read_bytes() == "é\n".encode()
    write_json_atomic(tmp_path / "j.json", {"a": [1, 2]})
    assert (tmp_path / "j.json").read_text() == '{\n "a": [\n  1,\n  2\n ]\n}'
    write_atomic(tmp_path / "r.csv", lambda f: csv.writer(f).writerows([["a", "b"], [1, 2]]), mode="w")
    assert (tmp_path / "r.csv").read_bytes() == b"a,b\r\n1,2\r\n"        # csv's own line ends
    assert sorted(q.name for q in tmp_path.iterdir()) == ["a.npz", "j.json", "r.csv", "s.md"]


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_a_failed_write_keeps_the_old_file_and_removes_its_temporary(tmp_path, exc):
    p = tmp_path / "records.csv"
    write_text_atomic(p, "old")

    def broken(f):
        f.write("half a fi")
        raise exc("killed")

    with pytest.raises(exc):
        write_atomic(p, broken, mode="w")
    assert p.read_text() == "old" and [q.name for q in tmp_path.iterdir()] == ["records.csv"]


def test_an_unknown_mode_is_refused(tmp_path):
    with pytest.raises(ValueError, match="mode"):
        write_atomic(tmp_path / "x", lambda f: None, mode="a")
