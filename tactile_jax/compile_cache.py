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
"""

from __future__ import annotations

import os
from pathlib import Path

OFF = ("off", "0", "false", "no", "none")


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
        return Path(jax.config.jax_compilation_cache_dir or os.environ["JAX_COMPILATION_CACHE_DIR"])
    folder = Path(path) if explicit else compilation_cache_dir()
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:                 # a read-only home: run without the cache, and say so
        import warnings
        warnings.warn(f"tactile_jax: compilation cache off, cannot create {folder} ({e}); "
                      "set TACTILE_JAX_COMPILE_CACHE to a writable folder", stacklevel=2)
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_secs))
    return folder
