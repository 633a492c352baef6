"""The command line of tactile_jax.db (in-process calls of its main)."""

import json

import trimesh

from tactile_jax import db as cli


def test_build_info_show_on_a_subset(tmp_path, capsys):
    out = tmp_path / "cache"
    assert cli.main(["build", "--objects", "paper5", "--out", str(out), "-q"]) == 0
    assert "database ready" in capsys.readouterr().out
    assert len(list(out.glob("db-paper5-*.npz"))) == 1
    assert cli.main(["info", "--objects", "paper5", "--out", str(out), "--json", "-q"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_objects"] == 5 and info["names"][:4] == ["pitcher", "cuboid", "sphere", "nut"]
    for key in ("n_feature_points", "fine_points", "coarse_points", "field_resolution", "build_seconds"):
        assert key in info
    assert set(info["fine_points"]) == set(info["names"])
    assert cli.main(["info", "--objects", "paper5", "--out", str(out), "-q"]) == 0
    assert "feature points" in capsys.readouterr().out
    png = tmp_path / "gallery.png"
    assert cli.main(["show", "--objects", "paper5", "--out", str(out), "-q", "--png", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_folder_with_a_bad_file(tmp_path, capsys):
    d = tmp_path / "meshes"
    d.mkdir()
    trimesh.creation.icosphere(radius=0.04).export(d / "ball.stl")
    (d / "bad.obj").write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    out = str(tmp_path / "c")
    assert cli.main(["build", "--folder", str(d), "--out", out, "-q"]) == 2
    err = capsys.readouterr().err
    assert "bad.obj" in err and "NaN" in err
    assert cli.main(["build", "--folder", str(d), "--out", out, "-q", "--skip-bad"]) == 0
    assert "skipped" in capsys.readouterr().out
    assert cli.main(["info", "--folder", str(d), "--out", out, "--json", "-q", "--skip-bad"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["names"] == ["ball"] and info["skipped"][0][0].endswith("bad.obj")
    assert cli.main(["info", "--objects", "nonsense", "--out", out, "-q"]) == 2
    assert "unknown object subset" in capsys.readouterr().err


def test_parts_subcommand_refuses_bad_settings_before_any_work(tmp_path, capsys):
    assert cli.main(["parts", "--objects", "edges20", "--out", str(tmp_path), "--scan-steps", "0", "-q"]) == 2
    assert "--scan-steps: must be ≥ 1" in capsys.readouterr().err
    assert cli.main(["parts", "--objects", "edges20", "--out", str(tmp_path), "--profile", "mars", "-q"]) == 2
    assert "--profile: 'mars'" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())                      # nothing was built
