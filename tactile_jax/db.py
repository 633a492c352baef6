"""Command line for the object database.

    python -m tactile_jax.db build --objects paper45          # or --folder PATH, or both (mixed)
    python -m tactile_jax.db info  --objects paper45 --json
    python -m tactile_jax.db show  --objects paper45 --png gallery.png
    python -m tactile_jax.db parts --objects edges20 --scan-steps 300   # the part database (§5.2)
    python -m tactile_jax.db fetch --kind random --count 20 --dest DIR # pybullet's public meshes

Every subcommand takes ``--out DIR`` (the cache folder; default ``$TACTILE_JAX_CACHE`` or
``~/.cache/tactile_jax``). ``info`` and ``show`` build the database first if it is not cached.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from .objects import catalog
from .objects.database import DatabaseParams, ObjectDatabase, default_cache_dir, load_database
from .objects.meshio import LoadOptions, MeshLoadError
from .objects.pybullet_objects import FetchError


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m tactile_jax.db", description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--objects", default=None,
                        help=f"catalog subset: {', '.join(catalog.SUBSETS)} or all (default paper45, "
                             "none with --folder; both given: one mixed database)")
    common.add_argument("--folder", type=Path, help="a folder of OBJ/STL/PLY/OFF/GLB meshes "
                                                    "(instead of the catalog, or with --objects beside it)")
    common.add_argument("--out", type=Path, default=None,
                        help=f"cache folder (default {default_cache_dir()})")
    common.add_argument("--scale", type=float, default=1.0, help="user meshes: coordinate scale (mm: 0.001)")
    common.add_argument("--max-extent", type=float, default=None,
                        help="user meshes: scale so the longest side is this many metres")
    common.add_argument("--max-size", type=float, default=LoadOptions.max_size,
                        help="user meshes: refuse a longest side over this many metres (default: %(default)s)")
    common.add_argument("--no-center", action="store_true", help="user meshes: keep their origin")
    common.add_argument("--skip-bad", action="store_true",
                        help="user meshes: skip files that cannot be used and report them")
    common.add_argument("--rebuild", action="store_true", help="build again and replace the cache entry")
    common.add_argument("--seed", type=int, default=0, help="laser-scanner seed")
    common.add_argument("--jobs", type=int, default=1,
                        help="objects built at once, each in a CPU process (0: one per CPU; default 1)")
    common.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    sub.add_parser("build", parents=[common], help="build (or load) and cache the database")
    fe = sub.add_parser("fetch", help="write public meshes of pybullet's data folder into a folder "
                                      "(objects outside the catalog: the open-set protocol, large databases)")
    fe.add_argument("--kind", choices=("random", "open"), default="random",
                    help="random: pybullet's 1,000 random objects; open: four open (non-watertight) meshes")
    fe.add_argument("--count", type=int, default=20, help="random objects to write (default 20)")
    fe.add_argument("--start", type=int, default=0, help="the first random object (0-999)")
    fe.add_argument("--dest", type=Path, required=True, help="the folder to write the meshes into")
    i = sub.add_parser("info", parents=[common], help="summarise the database")
    i.add_argument("--json", action="store_true", help="print JSON")
    s = sub.add_parser("show", parents=[common], help="write a PNG gallery of the objects (Fig. 7)")
    s.add_argument("--png", type=Path, default=Path("db_gallery.png"), help="output file")
    s.add_argument("--clouds", action="store_true", help="draw the coarse clouds instead of meshes")
    pp = sub.add_parser("parts", parents=[common],
                        help="build (or load) the part database by edge following (§5.2) and list its parts")
    pp.add_argument("--scan-steps", type=int, default=300, help="scan steps per object (default 300)")
    pp.add_argument("--profile", default="ground", help="sensing profile of the scan (ground, underwater)")
    return p


class _NotSkipped(logging.Filter):
    """The CLI prints each skipped file itself (with the table); the library's warning of the
    same line would print it twice."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("skipped ")


def _load(a) -> ObjectDatabase:
    db_log = logging.getLogger("tactile_jax.objects.database")
    if not any(isinstance(f, _NotSkipped) for f in db_log.filters):
        db_log.addFilter(_NotSkipped())
    opts = LoadOptions(scale=a.scale, max_extent=a.max_extent, center=not a.no_center, max_size=a.max_size)
    return load_database(a.objects, folder=a.folder, params=DatabaseParams(seed=a.seed), out=a.out,
                         load_options=opts, skip_bad=a.skip_bad, progress=not a.quiet,
                         rebuild=a.rebuild, jobs=a.jobs)


def _table(db: ObjectDatabase) -> str:
    s = db.summary()
    skipped = [f"skipped {p}: {r}" for p, r in s["skipped"]]
    rows = [f"{'object':<18} {'fine':>7} {'coarse':>7} {'cell mm':>8} {'scans':>6}"]
    for n in db.names:
        rows.append(f"{n:<18} {s['fine_points'][n]:>7} {s['coarse_points'][n]:>7} "
                    f"{s['field_cell_mm'][n]:>8.2f} {(s['scans'] or {}).get(n, '-'):>6}")
    rows.append(f"{db.n_objects} objects, {s['n_feature_points']} feature points (FPFH-33), "
                f"fine {s['fine_res_mm']} mm / coarse {s['coarse_res_mm']} mm voxels, "
                f"{s['field_resolution']}^3 fields, built in {s['build_seconds']} s")
    return "\n".join(rows + skipped)


def main(argv: list[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    try:
        if a.command == "build":
            t0 = time.perf_counter()
            db = _load(a)
            print(_table(db) if not a.quiet else "\n".join(f"skipped {p}: {r}" for p, r in db.summary()["skipped"]))
            print(f"database ready in {time.perf_counter() - t0:.1f} s: {dict(db.info).get('cache_file')}")
        elif a.command == "fetch":
            from .objects import fetch_pybullet_objects
            dest = fetch_pybullet_objects(a.dest, a.kind, a.count, a.start)
            print(f"meshes in {dest} (where they came from: {dest / 'SOURCE.md'}); use them with "
                  f"--folder {dest} or db.folder={dest}")
        elif a.command == "info":
            db = _load(a)
            print(json.dumps(db.summary(), indent=1) if a.json else _table(db))
        elif a.command == "parts":
            from .exploration import PartScanParams, load_part_database
            from .sensing import PROFILES
            if a.scan_steps < 1:
                raise ValueError(f"--scan-steps: must be ≥ 1, got {a.scan_steps}")
            if a.profile not in PROFILES:
                raise ValueError(f"--profile: {a.profile!r} is not one of {sorted(PROFILES)}")
            db = _load(a)
            t0 = time.perf_counter()
            pdb, report = load_part_database(db, None, PROFILES[a.profile],
                                             PartScanParams(n_steps=a.scan_steps), seed=a.seed, out=a.out,
                                             progress=not a.quiet)
            rows = [f"{'object':<18} {'parts':>5} {'edge points':>11} {'cone jumps':>10}"]
            for n in db.names:
                rows.append(f"{n:<18} {report['parts'].get(n, 0):>5} {report['edge_points'].get(n, 0):>11} "
                            f"{report['jumps'].get(n, 0):>10}")
            rows.append(f"{pdb.n_parts} parts over {db.n_objects} objects (the paper: 64 over 20), "
                        f"ready in {time.perf_counter() - t0:.1f} s")
            print("\n".join(rows))
        elif a.command == "show":
            from .viz import gallery
            db = _load(a)
            path = gallery(db, a.png, clouds=a.clouds)
            print(f"wrote {path}")
    except (MeshLoadError, FetchError, KeyError, ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
