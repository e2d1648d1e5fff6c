"""JAX's persistent compilation cache, as the command line uses it.

XLA compilation is most of a short command's time (a ``bayeslag limits`` on 1491 events: ~10 s
of a 12–15 s process). The persistent cache keeps compiled executables on disk, keyed by the
program, the JAX version and the machine, so a second process reuses them.

Where: ``$BAYESLAG_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/bayeslag/jax`` (default
``~/.cache/bayeslag/jax``). Off: ``BAYESLAG_NO_CACHE=1`` or the command line's ``--no-cache``.
Size: at most :data:`MAX_BYTES`, least recently used entries evicted. Concurrent processes
share it safely: with a size limit JAX takes a file lock (the ``filelock`` package) around every
read and write, so no process reads an entry another one is still writing. The limit search's
whole executable is kept too, in the subfolder :data:`EXPORT_SUBFOLDER`
(:mod:`bayeslag._internal.exported`), so that a second process skips its tracing and lowering
as well (``BAYESLAG_NO_EXPORT=1`` keeps the compilation cache and leaves this one out).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["EXPORT_SUBFOLDER", "MAX_BYTES", "MIN_COMPILE_SECONDS", "cache_dir",
           "enable_compilation_cache"]

#: Upper bound of the cache folder's size [bytes] (JAX evicts the least recently used entries).
MAX_BYTES = 2 * 1024 ** 3
#: Subfolder of the cache folder with the stored executables
#: (:mod:`bayeslag._internal.exported`); JAX's own entries sit beside it.
EXPORT_SUBFOLDER = "bayeslag-exported"
#: Programs that compile faster than this [s] are not written (their reading costs as much).
MIN_COMPILE_SECONDS = 0.0


def cache_dir() -> Path | None:
    """The cache folder, or None when ``BAYESLAG_NO_CACHE`` turns the cache off."""
    if os.environ.get("BAYESLAG_NO_CACHE", "").strip() not in ("", "0"):
        return None
    explicit = os.environ.get("BAYESLAG_CACHE_DIR", "").strip()
    if explicit:
        return Path(explicit).expanduser()
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or str(Path("~/.cache").expanduser())
    return Path(base) / "bayeslag" / "jax"


def enable_compilation_cache(path: str | os.PathLike[str] | None = None) -> Path | None:
    """Turn on JAX's persistent compilation cache in ``path`` (default :func:`cache_dir`).

    Call it before anything is compiled. Returns the folder in use, or None when the cache is
    off (``BAYESLAG_NO_CACHE``) or the folder cannot be created or written (a read-only home:
    the command then runs as without a cache, only slower).

    Raises
    ------
    ValueError
        ``BAYESLAG_CACHE_DIR`` (or ``path``) names something that is not a folder.
    """
    import jax

    folder = Path(path).expanduser() if path is not None else cache_dir()
    if folder is None:
        return None
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"the compilation cache {folder} (BAYESLAG_CACHE_DIR) is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    if not os.access(folder, os.W_OK | os.X_OK):
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    # the limit search's executable beside it, so a second process skips tracing it too
    from bayeslag._internal.exported import enable_export_store

    if os.environ.get("BAYESLAG_NO_EXPORT", "").strip() in ("", "0"):
        enable_export_store(folder / EXPORT_SUBFOLDER)
    return folder
