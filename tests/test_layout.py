"""The house rules that a reader can check by grep: nobody imports another module's private
names (tactile_jax, experiments, notebooks and tests alike), and each rigid-transform kernel
is defined once, in geometry/se3.py."""

import ast
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _sources():
    for folder in ("tactile_jax", "experiments", "tests"):
        for p in sorted((ROOT / folder).rglob("*.py")):
            yield p.relative_to(ROOT), p.read_text(encoding="utf-8")
    for p in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(p.read_text(encoding="utf-8"))["cells"]
        yield p.relative_to(ROOT), "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")


def test_no_private_name_is_imported_from_another_module():
    found = []
    for rel, text in _sources():
        for node in ast.walk(ast.parse(text, str(rel))):
            if isinstance(node, ast.ImportFrom) and node.module != "__future__":
                for a in node.names:
                    if a.name.startswith("_"):
                        found.append(f"{rel}:{node.lineno}: from {'.' * node.level}{node.module or ''} import {a.name}")
            elif isinstance(node, ast.Import):
                found += [f"{rel}:{node.lineno}: import {a.name}" for a in node.names
                          if any(part.startswith("_") and not part.startswith("__") for part in a.name.split("."))]
    assert not found, "private names imported:\n" + "\n".join(found)


def test_rigid_transforms_are_defined_once():
    kernels = {"kabsch", "so3_exp", "so3_log", "inverse", "transform", "make_pose", "frame_from_z"}
    where = {}
    for rel, text in _sources():
        if rel.parts[0] != "tactile_jax":
            continue
        for node in ast.walk(ast.parse(text, str(rel))):
            if isinstance(node, ast.FunctionDef) and node.name.lstrip("_") in kernels:
                where.setdefault(node.name.lstrip("_"), []).append(str(rel))
    assert where and all(v == ["tactile_jax/geometry/se3.py"] for v in where.values()), where
