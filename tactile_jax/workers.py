"""Per-object work in parallel processes: the database build and the true geometry of large
databases (issue 25: 1,000 objects take about 25 minutes one after another on one core).

Each object's build is independent (its laser-scanner seed comes from its name), so the objects
are handed to a pool of ``jobs`` processes and the results come back in input order, equal to a
serial build's. With a :class:`Checkpoint`, each object's result is also kept on disk as it
ends, so that a build cut short (a kill, a device call's time limit) goes on from the objects it
had finished. The processes are *spawned* (not forked: a forked JAX runtime is not safe) and
compute on the CPU (``JAX_PLATFORMS=cpu``), so that on a GPU machine they neither take device
memory nor contend for the device; the parent keeps the device for the runs. Each process pays
its start (importing JAX, about 3 s) and compiles its own programs once (the persistent
compilation cache shares them between processes), so a few objects are faster built serially.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .files import write_atomic

__all__ = ["map_objects", "Checkpoint", "default_jobs", "uses_processes", "mesh_to_send", "mesh_received",
           "worker_environment"]

log = logging.getLogger(__name__)


class Checkpoint:
    """Each object's result of one :func:`map_objects` kept on disk as it ends, so that a build
    cut short resumes with the objects it had not finished (issue 25: a GPU call's time limit cut
    the 999-object true geometry at 896 objects, and all of it was built again).

    ``folder`` belongs to one build: name it by the build's cache key, so that another build
    (other meshes, other settings) never reads it. It holds ``<index>.npz`` per finished object,
    written atomically with the object's name; a file whose name differs or that cannot be read
    is built again. ``to_arrays(result)`` gives the result as named NumPy arrays and
    ``from_arrays(arrays)`` the result back, equal array for array. :meth:`clear` removes the
    folder once the build's own file is written. A folder that cannot be written (a read-only or
    full disk) only stops the keeping, with a warning; the build goes on."""

    def __init__(self, folder: str | os.PathLike, to_arrays: Callable[[Any], dict],
                 from_arrays: Callable[[dict], Any]):
        self.folder, self.to_arrays, self.from_arrays = Path(folder), to_arrays, from_arrays
        self._writable = True

    def _path(self, i: int) -> Path:
        return self.folder / f"{i:05d}.npz"

    def load(self, i: int, name: str):
        """Object ``i``'s kept result, or None where there is none (or it is not ``name``'s)."""
        import numpy as np
        path = self._path(i)
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            if str(arrays.pop("__name__")) != name:
                return None
            return self.from_arrays(arrays)
        except Exception as e:                                   # truncated or foreign: build it again
            log.warning("%s: kept result of %r unreadable (%s); building it again", path, name, e)
            return None

    def save(self, i: int, name: str, result) -> None:
        import numpy as np
        if not self._writable:
            return
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            arrays = {k: np.asarray(v) for k, v in self.to_arrays(result).items()}
            write_atomic(self._path(i), lambda f: np.savez(f, __name__=np.array(name), **arrays))
        except OSError as e:
            self._writable = False
            log.warning("%s: the objects' results cannot be kept (%s); a cut build will start again", self.folder, e)

    def clear(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


def default_jobs() -> int:
    """The processes a large build uses when asked for ``jobs=0``: the CPUs this process may
    run on (``os.sched_getaffinity``, else ``os.cpu_count``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                                   # not on Linux
        return max(1, os.cpu_count() or 1)


def uses_processes(jobs: int, n_items: int) -> bool:
    """Whether :func:`map_objects` with ``jobs`` hands ``n_items`` items to processes."""
    return min(default_jobs() if jobs == 0 else jobs, n_items) > 1


def mesh_to_send(mesh, in_processes: bool):
    """A mesh as a task carries it: the mesh itself in this process, its ``(vertices, faces)``
    arrays to a worker process (NumPy pickles; the mesh's caches need not travel)."""
    if not in_processes:
        return mesh
    import numpy as np
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def mesh_received(m):
    """The mesh of a task made by :func:`mesh_to_send` (rebuilt unprocessed from its arrays)."""
    if isinstance(m, tuple):
        import trimesh
        return trimesh.Trimesh(*m, process=False)
    return m


def _cpu_only() -> None:
    # before the worker's first JAX call (the module imports do not start a backend). The
    # environment variable alone is too late: unpickling this initializer imports jax, which
    # reads JAX_PLATFORMS at import, so on a GPU machine every worker took the GPU (and the
    # sixteen workers of a build ran out of its memory). The config update still applies, as no
    # backend has started yet; the parent also sets the variable for the processes it spawns.
    os.environ["JAX_PLATFORMS"] = "cpu"
    import jax
    jax.config.update("jax_platforms", "cpu")


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def worker_environment(jobs: int, cpus: int | None = None) -> dict[str, str]:
    """The environment variables a spawned worker of a ``jobs``-process pool starts with: JAX on
    the CPU, and each process's thread pools (XLA's, OpenMP's, BLAS's) cut to its share of the
    ``cpus`` (default :func:`default_jobs`), at least one thread (XLA's only where the share is
    one thread, as with ``jobs=0``).

    Without the cut every process starts one thread per CPU in each pool, so ``jobs`` processes
    run ``jobs`` × CPUs compute threads: on a 16-core GPU machine the 999-object build took
    329 s with 16 processes, 5.3 s per object and process, where this project's 2-core machine
    takes 1.7 s with 2 (2026-12-24; that build ran before the cut). On the 2-core machine the cut
    makes a 25-object build (paper5 + 20 random objects, 2 processes) 14 % faster, 31.3 → 26.9 s,
    bit-identical."""
    cpus = default_jobs() if cpus is None else cpus
    threads = max(1, cpus // max(1, jobs))
    env = {"JAX_PLATFORMS": "cpu", **{v: str(threads) for v in _THREAD_VARS}}
    if threads == 1:
        # XLA's CPU client has no documented thread-count setting; these two flags are the
        # known way to run its programs on one thread
        xla = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
        env["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {xla}".strip()
    return env


@contextlib.contextmanager
def _cpu_environment(jobs: int):
    # spawned workers start with worker_environment(jobs) (this process's jax and BLAS read
    # theirs at import and keep them); this process's own variables are restored afterwards
    env = worker_environment(jobs)
    before = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def map_objects(fn: Callable[[Any], Any], items: Sequence[Any], names: Sequence[str], jobs: int = 1,
                desc: str = "", progress: bool = True, checkpoint: Checkpoint | None = None) -> list:
    """``[fn(x) for x in items]``, in ``jobs`` spawned CPU processes when ``jobs > 1`` (``0``:
    :func:`default_jobs`), with a progress bar over the objects. ``fn`` must be a module-level
    function and the items picklable. ``names`` (one per item) name the object in the error
    when ``fn`` fails: ``RuntimeError("<desc>: object 'x' failed: ...")``, raised after the other
    processes are stopped. ``checkpoint``: the results kept by an earlier call that was cut short
    are read instead of computed, and each new one is kept as it ends (:class:`Checkpoint`)."""
    from tqdm.auto import tqdm
    if len(names) != len(items):
        raise ValueError(f"map_objects: {len(items)} items but {len(names)} names")
    jobs = default_jobs() if jobs == 0 else jobs
    if jobs < 0:
        raise ValueError(f"jobs must be ≥ 0 (0: one process per CPU), got {jobs}")
    out: list = [None] * len(items)
    left = list(range(len(items)))
    if checkpoint is not None:
        kept = {i: r for i in left if (r := checkpoint.load(i, names[i])) is not None}
        for i, r in kept.items():
            out[i] = r
        left = [i for i in left if i not in kept]
        if kept:
            log.info("%s: %d of %d objects kept by a build that was cut short (%s)", desc or "map_objects",
                     len(kept), len(items), checkpoint.folder)

    jobs = min(jobs, len(left))
    bar = tqdm(total=len(items), initial=len(items) - len(left), desc=desc, unit="obj", disable=not progress)

    def ended(i, r):
        out[i] = r
        if checkpoint is not None:
            checkpoint.save(i, names[i], r)
        bar.update()
    try:
        if jobs <= 1:
            for i in left:
                ended(i, _named(fn, items[i], names[i], desc))
            return out
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool
        with _cpu_environment(jobs), \
                ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"), initializer=_cpu_only) as pool:
            futures = {pool.submit(fn, items[i]): i for i in left}
            pending = set(futures)
            while pending:
                # each object as it ends: the bar moves, and a failure stops the rest at once
                # (FIRST_EXCEPTION would return only then, or when every object had ended)
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    i = futures[f]
                    e = f.exception()
                    if e is not None:
                        for g in pending:
                            g.cancel()
                        hint = ("; a worker process stopped: if this runs from a script, put its top level "
                                "under `if __name__ == \"__main__\":` (worker processes import the main "
                                "module again), or build with jobs=1" if isinstance(e, BrokenProcessPool) else "")
                        raise RuntimeError(f"{desc}: object {names[i]!r} failed: {e}{hint}") from e
                    ended(i, f.result())
        return out
    finally:
        bar.close()


def _named(fn, x, name, desc):
    try:
        return fn(x)
    except Exception as e:
        raise RuntimeError(f"{desc}: object {name!r} failed: {e}") from e
