"""The persistent XLA compilation cache, on by default.

A whole exploration run compiles for about a minute on two CPU cores (about 50 s on an H100), and
the program depends only on shapes (:mod:`tactile_jax.config`: real values and seeds are traced).
So the compiled programs are kept on disk and a second ``make demo``, a rerun of a figure, every
job of a sweep and every pytest worker read them back instead of compiling again. jax keys each
entry by the program's HLO, the jax/XLA versions and the device, so a stale entry is only a miss
and never changes a result.

Where: ``$TACTILE_JAX_COMPILE_CACHE`` if set (a folder), else ``<cache folder>/xla`` under the
project's cache folder (``$TACTILE_JAX_CACHE``, else ``~/.cache/tactile_jax``; see
:func:`~tactile_jax.default_cache_dir`). Turn it off with ``TACTILE_JAX_COMPILE_CACHE=off``. A
cache folder the user already gave jax (``JAX_COMPILATION_CACHE_DIR`` or
``jax.config.update("jax_compilation_cache_dir", ...)``) is left as it is.

XLA's cache removes the compilation but not the Python around it: tracing the run program
(vmap/scan batching rules over the whole exploration run) and lowering it to StableHLO take
about 12 s on two CPU cores, a quarter of a first call. :class:`ExportedProgram` keeps the
*traced* program too (``jax.export``, serialized beside the XLA entries in ``exported/``), so a
second process reads it back, and XLA's cache then finds the compiled program for it: no trace,
no lowering, no compilation. An entry's name hashes everything a trace depends on (see
:func:`_trace_fingerprint`); anything else is a miss, never a changed result.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from pathlib import Path
from typing import Any, Callable

from .files import write_atomic

OFF = ("off", "0", "false", "no", "none")
_IN_USE: list = [None]         # the folder enable_compilation_cache set (None: off)


def compilation_cache_dir() -> Path | None:
    """The folder the persistent compilation cache uses by default (None: turned off)."""
    v = os.environ.get("TACTILE_JAX_COMPILE_CACHE", "").strip()
    if v.lower() in OFF:
        return None
    if v:
        return Path(v)
    from .objects.database import default_cache_dir
    return default_cache_dir() / "xla"


def enable_compilation_cache(path: str | os.PathLike | None = None, min_compile_secs: float = 1.0) -> Path | None:
    """Turn on jax's persistent compilation cache in ``path`` (default: :func:`compilation_cache_dir`).

    Programs that compile in under ``min_compile_secs`` are not written (they cost more to read
    than to build). Returns the folder in use, or None when the cache is off. Called once when
    ``tactile_jax`` is imported; call it again to move the cache.
    """
    import jax
    explicit = path is not None
    if not explicit and (os.environ.get("JAX_COMPILATION_CACHE_DIR") or jax.config.jax_compilation_cache_dir):
        _IN_USE[0] = Path(jax.config.jax_compilation_cache_dir or os.environ["JAX_COMPILATION_CACHE_DIR"])
        return _IN_USE[0]
    folder = Path(path) if explicit else compilation_cache_dir()
    _IN_USE[0] = None
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:                 # a read-only home: run without the cache, and say so
        import warnings
        warnings.warn(f"tactile_jax: compilation cache off, cannot create {folder} ({e}); "
                      "point TACTILE_JAX_CACHE at a writable folder (or set TACTILE_JAX_COMPILE_CACHE=off)",
                      stacklevel=2)
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_secs))
    _IN_USE[0] = folder
    return folder


_SOURCE_HASH: list = [None]


def _source_hash() -> str:
    """sha256 of every file of the tactile_jax package (its code and the gripper's MJCF)."""
    if _SOURCE_HASH[0] is None:
        root = Path(__file__).resolve().parent
        h = hashlib.sha256()
        for p in sorted(root.rglob("*")):
            if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".pyc", ".pyo"):
                h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
        _SOURCE_HASH[0] = h.hexdigest()
    return _SOURCE_HASH[0]


def _export_platform(leaves) -> str:
    """The platform name jax.export lowers for, for the arguments' device. A device reports
    ``"gpu"`` for CUDA and ROCm alike, while an exported program must name ``"cuda"`` or
    ``"rocm"``: a program exported for ``"gpu"`` refuses to run on a CUDA device."""
    import jax
    platform = next(iter(leaves[0].devices())).platform if leaves and hasattr(leaves[0], "devices") \
        else jax.default_backend()
    if platform == jax.default_backend():
        return jax.export.default_export_platform()
    return {"gpu": "cuda"}.get(platform, platform)


def _trace_fingerprint(name: str, static: Any, in_tree, avals, platform: str) -> str:
    """What a trace depends on: the package's files, the versions of the libraries that run at
    trace time (jax, jaxlib, numpy, scipy, mujoco: the gripper's kinematics is read from the
    compiled MjModel), jax's tracing flags, the static part of the configuration (``repr``), the
    arguments' tree, shapes and dtypes, and the target platform."""
    import jax
    import jaxlib
    import numpy
    import scipy
    try:
        import mujoco
        mj = mujoco.__version__
    except ImportError:                  # pragma: no cover - mujoco is a dependency
        mj = "-"
    parts = [name, _source_hash(), jax.__version__, jaxlib.__version__, numpy.__version__,
             scipy.__version__, mj, str(jax.config.jax_enable_x64),
             str(jax.config.jax_default_matmul_precision), repr(static), str(in_tree),
             repr([(tuple(a.shape), str(a.dtype)) for a in avals]), platform]
    return hashlib.sha256("\x1f".join(parts).encode()).hexdigest()[:32]


def exported_dir() -> Path | None:
    """Where traced programs are kept (``<compilation cache>/exported``; None: cache off)."""
    return None if _IN_USE[0] is None else Path(_IN_USE[0]) / "exported"


class ExportedProgram:
    """``jax.jit(fun)`` for one device, with the traced program kept on disk (``jax.export``).

    ``fun`` takes and returns pytrees of arrays (typed PRNG keys excepted: pass ``key_data``).
    ``static`` is whatever ``fun`` closes over that changes the program (the static part of a
    configuration); its ``repr`` goes into the entry's name with the arguments' shapes. On the
    first call at a signature the program is read from ``exported_dir()`` if an entry exists (and
    its checksum holds); otherwise it is traced, exported and written (atomically). The call
    itself goes through ``jax.jit`` of the exported program, so XLA's persistent cache serves its
    compilation. ``traced`` and ``loaded`` count the two cases. ``folder``: where the entries go
    (default: :func:`exported_dir`, looked up at the first call). With ``on_disk=False``, the
    compilation cache off, or without ``flatbuffers`` (jax's serializer), this is plain ``jax.jit``.
    """

    def __init__(self, name: str, fun: Callable, static: Any, folder: str | os.PathLike | None = None,
                 on_disk: bool = True):
        self.name, self.fun, self.static = name, fun, static
        self.folder, self.on_disk = folder, on_disk
        self._calls: dict = {}
        self.traced = self.loaded = 0

    def __call__(self, *args):
        import jax
        leaves, in_tree = jax.tree.flatten(args)
        sig = (in_tree, tuple((tuple(a.shape), str(a.dtype)) for a in leaves))
        if sig not in self._calls:
            self._calls[sig] = self._program(leaves, in_tree)
        call, out_tree = self._calls[sig]
        ys = call(*leaves)                   # traces first where nothing was read back
        return jax.tree.unflatten(out_tree[0], ys)

    def _program(self, leaves, in_tree):
        import jax
        folder = (Path(self.folder) if self.folder is not None else exported_dir()) if self.on_disk else None
        platform = _export_platform(leaves)
        out_tree: list = [None]

        def flat(*xs):
            out = self.fun(*jax.tree.unflatten(in_tree, xs))
            ys, out_tree[0] = jax.tree.flatten(out)
            return ys

        try:
            import flatbuffers  # noqa: F401  (jax.export's serializer needs it)
        except ImportError:
            folder = None
        if folder is None:
            self.traced += 1
            return jax.jit(flat), out_tree
        path = folder / f"{self.name}-{_trace_fingerprint(self.name, self.static, in_tree, leaves, platform)}.bin"
        exported = self._read(path, out_tree)
        if exported is None:
            exported = jax.export.export(jax.jit(flat), platforms=(platform,))(*leaves)
            self.traced += 1
            payload = pickle.dumps({"exported": exported.serialize(), "out_tree": out_tree[0]})
            try:
                folder.mkdir(parents=True, exist_ok=True)
                write_atomic(path, lambda f: f.write(hashlib.sha256(payload).digest() + payload))
            except OSError:                  # a read-only cache: the program still runs
                pass
        else:
            self.loaded += 1
        return jax.jit(exported.call), out_tree

    @staticmethod
    def _read(path: Path, out_tree: list):
        """The exported program of an entry, or None (missing, damaged or unreadable: a miss)."""
        import jax
        try:
            blob = path.read_bytes()
        except OSError:
            return None
        digest, payload = blob[:32], blob[32:]
        if hashlib.sha256(payload).digest() != digest:
            return None
        try:
            d = pickle.loads(payload)
            exported = jax.export.deserialize(bytearray(d["exported"]))
        except Exception:                    # an entry of another jax, or damaged: trace again
            return None
        out_tree[0] = d["out_tree"]
        return exported
