import csv

import pytest

from tactile_jax import sense


@pytest.mark.slow      # a CLI process that compiles its grasp program, 27 s of make test's 15 minutes: make test-slow
def test_sense_cli_writes_pictures_and_table(db45, cache_dir, tmp_path):
    out = tmp_path / "sense"
    rc = sense.main(["--cache", str(cache_dir), "--object", "cube_6cm", "--profile", "underwater", "--strategy", "cone",
                     "--grasps", "2", "--tries", "2", "--noiseless", "--out", str(out)])
    assert rc == 0
    for name in ("tactile_00.png", "tactile_01.png", "fusion.png", "grasps.csv"):
        assert (out / name).stat().st_size > 1000 or name.endswith(".csv")
    rows = list(csv.DictReader(open(out / "grasps.csv")))
    assert [int(r["grasp"]) for r in rows] == [1, 2]
    assert all(1 <= int(r["tries"]) <= 2 for r in rows)
    assert int(rows[-1]["cloud_points"]) >= int(rows[0]["cloud_points"])


def test_sense_cli_rejects_unknown_object(db45, cache_dir, capsys):
    assert sense.main(["--cache", str(cache_dir), "--object", "no_such_thing"]) == 2
    assert "no_such_thing" in capsys.readouterr().err
