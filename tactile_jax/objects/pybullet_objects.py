"""Public object meshes from the pybullet package's data folder, fetched at build time.

The open-set protocol needs objects that are *not* in the catalog, and the scaling work needs
many objects; neither may be committed to this repository. pybullet ships its data folder
(``pybullet_data``) inside its wheel on PyPI, so the meshes are fetched like a dependency: from
an installed ``pybullet_data`` if there is one, else by ``pip download pybullet`` (about 100 MB,
through the user's own pip configuration and index) into the cache, and the chosen meshes are
extracted from the wheel. Two kinds:

* ``random``: ``random_urdfs/000`` to ``999``, the 1,000 "random objects" of pybullet's grasping
  examples: watertight procedurally generated blobs, scaled as their URDF says (0.015 m per unit:
  about 6-12 cm across), written as ``random_NNN.stl``.
* ``open``: everyday meshes that are *not* watertight (open edges, duplicated seams): the toy
  cube, cylinder and prism (``toys/``) and the mug's visual mesh (``objects/mug.obj``), in metres
  as shipped, written as ``open_<name>.obj``. They test the simulator's true geometry of open
  meshes (issue 25, point 1).

The folder written is an ordinary folder of meshes (``db.folder=...``, ``load_database(folder=)``),
with ``SOURCE.md`` saying where each file came from. pybullet is zlib-licensed; its data folder's
files carry their own notes in the wheel.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import trimesh

#: the pybullet release whose data folder is read (the meshes do not change between releases)
PYBULLET_VERSION = "3.2.7"
#: the open (non-watertight) meshes, in metres as shipped: file name -> member of the wheel
OPEN_MESHES = {"open_toy_cube.obj": "pybullet_data/toys/cube.obj",
               "open_toy_cylinder.obj": "pybullet_data/toys/cylinder.obj",
               "open_toy_prism.obj": "pybullet_data/toys/prism.obj",
               "open_mug.obj": "pybullet_data/objects/mug.obj"}
N_RANDOM = 1000


class FetchError(RuntimeError):
    """The pybullet data could not be found or fetched; the message says what to do."""


def _installed_data() -> Path | None:
    try:
        import pybullet_data                        # noqa: PLC0415  (optional)
    except ImportError:
        return None
    return Path(pybullet_data.getDataPath()).parent


def _wheel(cache: Path) -> Path:
    """The pybullet wheel in ``cache`` (downloaded once with pip)."""
    have = sorted(cache.glob(f"pybullet-{PYBULLET_VERSION}-*.whl"))
    if have:
        return have[0]
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:", "-q",
               "-d", tmp, f"pybullet=={PYBULLET_VERSION}"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        got = sorted(Path(tmp).glob("pybullet-*.whl"))
        if r.returncode != 0 or not got:
            raise FetchError("could not download the pybullet wheel (its data folder holds the meshes): "
                             f"`{' '.join(cmd[2:])}` said: {(r.stderr or r.stdout).strip()[-400:]}; "
                             "install pybullet (pip install pybullet) or check pip's index settings")
        os.replace(got[0], cache / got[0].name)
    return sorted(cache.glob(f"pybullet-{PYBULLET_VERSION}-*.whl"))[0]


class _Source:
    """Reads members (``pybullet_data/...``) from an installed data folder or from the wheel."""

    def __init__(self, cache: Path):
        self.root = _installed_data()
        self.zip = None if self.root is not None else zipfile.ZipFile(_wheel(cache))
        self.where = str(self.root / "pybullet_data") if self.root is not None else self.zip.filename

    def read(self, member: str) -> bytes:
        if self.root is not None:
            return (self.root / member).read_bytes()
        return self.zip.read(member)


def _urdf_scale(urdf: str) -> float:
    m = re.search(r'<mesh[^>]*scale="([^"]+)"', urdf)
    if m is None:
        return 1.0
    s = np.asarray(m.group(1).split(), float)
    if not np.allclose(s, s[0]):
        raise FetchError(f"a URDF scales its mesh unevenly ({m.group(1)}); only even scales are read")
    return float(s[0])


def fetch_pybullet_objects(dest: str | os.PathLike, kind: str = "random", count: int = 20, start: int = 0,
                           cache: str | os.PathLike | None = None) -> Path:
    """Write pybullet's meshes of ``kind`` (``random`` or ``open``) into the folder ``dest``.

    ``random``: objects ``start`` to ``start + count - 1`` of the 1,000. ``open``: the four open
    meshes (``count`` and ``start`` are ignored). Files already in ``dest`` are kept (a second
    call downloads nothing). ``cache``: where the wheel is kept (default: the database cache,
    :func:`~tactile_jax.objects.database.default_cache_dir`). Returns ``dest``.
    """
    from ..files import write_atomic
    from .database import default_cache_dir
    if kind not in ("random", "open"):
        raise ValueError(f"fetch_pybullet_objects: kind must be 'random' or 'open', got {kind!r}")
    if kind == "random" and not (0 <= start and count >= 1 and start + count <= N_RANDOM):
        raise ValueError(f"fetch_pybullet_objects: objects {start}..{start + count - 1} asked for; pybullet "
                         f"has random objects 0..{N_RANDOM - 1}")
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    if kind == "random":
        want = {f"random_{i:03d}.stl": i for i in range(start, start + count)}
    else:
        want = dict(OPEN_MESHES)
    todo = {k: v for k, v in want.items() if not (dest / k).exists()}
    lines = []
    if todo:
        src = _Source(Path(cache) if cache is not None else default_cache_dir() / "pybullet")
        for name, what in todo.items():
            if kind == "random":
                base = f"pybullet_data/random_urdfs/{what:03d}/{what:03d}"
                scale = _urdf_scale(src.read(base + ".urdf").decode())
                mesh = trimesh.load(trimesh.util.wrap_as_stream(src.read(base + ".obj")), file_type="obj",
                                    force="mesh", process=False)
                mesh.apply_scale(scale)
                write_atomic(dest / name, lambda f, m=mesh: f.write(m.export(file_type="stl")))
                lines.append(f"- `{name}`: `{base}.obj`, scaled by {scale:g} as its URDF says")
            else:
                data = src.read(what)
                write_atomic(dest / name, lambda f, d=data: f.write(d))
                lines.append(f"- `{name}`: `{what}`, as shipped (metres)")
        note = dest / "SOURCE.md"
        head = "" if note.exists() else (
            "# Where these meshes come from\n\nFetched by `tactile_jax.objects.fetch_pybullet_objects` from the "
            f"data folder of pybullet {PYBULLET_VERSION} (zlib license; {src.where}).\n\n")
        with open(note, "a", encoding="utf-8") as f:
            f.write(head + "\n".join(lines) + "\n")
    return dest


__all__ = ["fetch_pybullet_objects", "FetchError", "OPEN_MESHES", "N_RANDOM", "PYBULLET_VERSION"]
