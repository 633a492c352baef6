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
    kernels = {"kabsch", "so3_exp", "so3_log", "inverse", "transform", "make_pose", "frame_from_z", "se3_exp",
               "se3_exp_unit_axis", "frame_from_z_unit", "frame", "rotation_angle"}
    where = {}
    for rel, text in _sources():
        if rel.parts[0] != "tactile_jax":
            continue
        for node in ast.walk(ast.parse(text, str(rel))):
            if isinstance(node, ast.FunctionDef) and node.name.lstrip("_") in kernels:
                where.setdefault(node.name.lstrip("_"), []).append(str(rel))
    assert where and all(v == ["tactile_jax/geometry/se3.py"] for v in where.values()), where


def test_the_public_api_is_an_explicit_list_and_experiments_use_only_it():
    """``tactile_jax.__all__`` is written out (not built from ``dir()``), every name in it exists,
    and experiments/ and notebooks/ reach the library only through it: ``tj.<name>`` with a name
    of ``__all__`` (a stage's namespace, such as ``tj.geometry``, counts) or a public module."""
    import importlib

    import tactile_jax as tj
    tree = ast.parse((ROOT / "tactile_jax" / "__init__.py").read_text(encoding="utf-8"))
    lists = [n.value for n in tree.body if isinstance(n, ast.Assign)
             and any(getattr(t, "id", None) == "__all__" for t in n.targets)]
    assert len(lists) == 1 and isinstance(lists[0], ast.List), "__all__ must be one literal list"
    names = [ast.literal_eval(e) for e in lists[0].elts]
    assert len(names) == len(set(names)) and all(hasattr(tj, n) for n in names)
    assert len(names) <= 90, f"{len(names)} top-level names: put the rest in their stage's namespace"
    outside = []
    for rel, text in _sources():
        if rel.parts[0] not in ("experiments", "notebooks"):
            continue
        for node in ast.walk(ast.parse(text, str(rel))):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "tj" \
                    and node.attr not in names:
                outside.append(f"{rel}:{node.lineno}: tj.{node.attr}")
            if isinstance(node, ast.ImportFrom) and node.module == "tactile_jax" and node.level == 0:
                for a in node.names:
                    if a.name not in names:
                        try:
                            importlib.import_module(f"tactile_jax.{a.name}")       # a public module
                        except ImportError:
                            outside.append(f"{rel}:{node.lineno}: from tactile_jax import {a.name}")
    assert not outside, "names outside the public API:\n" + "\n".join(outside)


def _module_imports():
    """Module-level imports between tactile_jax's modules: {module: {imported module}} (imports
    inside functions are left out: they run on call, not at import)."""
    pkg_root = ROOT / "tactile_jax"
    graph = {}
    for p in sorted(pkg_root.rglob("*.py")):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        mod = ".".join(parts[:-1] if is_pkg else parts)
        here = mod.split(".") if is_pkg else mod.split(".")[:-1]
        deps = set()
        for node in ast.parse(p.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.ImportFrom) and node.level:
                base = here[: len(here) - node.level + 1]
                if node.module:
                    deps.add(".".join(base + [node.module]))
                else:                                      # from . import catalog: submodules
                    deps.update(".".join(base + [a.name]) for a in node.names)
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tactile_jax"):
                deps.add(node.module)
        graph[mod] = {d for d in deps if d != mod}
    return graph


#: which rooms a room may import at module level: the pipeline's stages, bottom up
ROOMS_MAY_IMPORT = {
    "config": set(), "files": set(), "workers": {"files"}, "compile_cache": {"files"}, "geometry": {"config"},
    "objects": {"config", "files", "workers", "geometry"},
    "sensing": {"config", "files", "workers", "geometry"},
    "estimation": {"config", "files", "geometry"},
    # estimation: next-best touch (exploration/info_gain.py) scores grasps by the filter's likelihood
    "exploration": {"config", "files", "geometry", "objects", "sensing", "estimation"},
    "analysis": {"config", "files", "geometry", "objects", "estimation"},     # files: the part fit cache
    "metrics": {"geometry", "estimation"},
    "runs": {"config", "geometry", "sensing", "exploration", "estimation", "metrics"},
    "experiment": {"config", "files", "objects", "sensing", "exploration", "estimation", "metrics", "runs"},
    "db": {"objects"}, "sense": {"tactile_jax", "objects", "sensing", "exploration", "viz"}, "viz": {"objects"},
}


def test_no_import_cycles_and_rooms_import_only_the_stages_below():
    graph = _module_imports()
    # a cycle among modules: depth-first search for a back edge
    state, cycles = {}, []

    def visit(m, path):
        state[m] = 1
        for d in graph.get(m, ()):
            if d not in graph:
                continue
            if state.get(d) == 1:
                cycles.append(" -> ".join(path[path.index(d):] + [d]) if d in path else f"{m} -> {d}")
            elif d not in state:
                visit(d, path + [d])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)

    room = lambda m: m.split(".")[1] if "." in m else m
    wrong = sorted(f"{m} imports {d}" for m, ds in graph.items() for d in ds
                   if m != "tactile_jax" and room(d) != room(m) and room(d) not in ROOMS_MAY_IMPORT[room(m)])
    assert not wrong, "imports against the pipeline's order:\n" + "\n".join(wrong)
