"""Compiled programs kept on disk, so that a second command neither traces nor lowers them.

JAX's persistent compilation cache (:mod:`bayeslag._internal.cache`) keeps the compiled
executables, but every process still traces and lowers a function before it can look the
executable up, and a program read back as ``jax.export`` StableHLO is lowered into a wrapper
again (for the limit search of ``bayeslag limits``: ~0.2 s of MLIR work and a LAPACK set-up
that imports SciPy's BLAS, before the cache read). :func:`exported_jit` wraps a function so
that, where a store is enabled (the command line enables it beside the compilation cache; see
:func:`enable_export_store`), the compiled executable is serialised
(``jax.experimental.serialize_executable``) the first time and loaded back by later processes,
which then only run it.

Key of a stored program (any change gives a new entry, never a stale program): the function's
name, its static arguments (``repr``), the tree structure of the array arguments (with the
static data of every node: template kinds, component counts), every leaf's shape and dtype,
the JAX and jaxlib versions, the backend and its platform version, the x64 flag,
``XLA_FLAGS``, the host CPU
(model and instruction-set flags: XLA's CPU code is built for the machine that compiled it,
so a cache folder shared between machines never hands one another's code), and a fingerprint
of bayeslag's own source files (their contents). Without a store (the library used
in-process) the wrapper is plain :func:`jax.jit`.

An entry is a pickle (what ``serialize_executable`` writes), so, as with JAX's own cache, the
folder must be the user's own: it is created private (mode 0700) and entries are not read
from a folder that others may write to.

Safe with concurrent processes: entries are written to a temporary file and renamed into
place; an unreadable, corrupt or foreign entry is removed and the program compiled and stored
again. The folder keeps at most :data:`MAX_ENTRIES` programs (the least recently used are
removed). A program the backend cannot serialise runs without being stored.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import stat
import tempfile
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax

__all__ = ["MAX_ENTRIES", "SUFFIX", "disable_export_store", "enable_export_store",
           "export_store", "exported_jit", "host_fingerprint", "read_entry",
           "source_fingerprint"]

#: Most programs kept in the store (each 0.1–1 MB compressed); older ones are removed first.
MAX_ENTRIES = 64
#: File name ending of a stored program.
SUFFIX = ".jaxexe"
#: Format of an entry: zlib-compressed pickle of (FORMAT, serialized executable, in_tree,
#: out_tree); another value is a foreign entry, compiled again.
FORMAT = "bayeslag-executable-1"

_STORE: list[Path | None] = [None]


def enable_export_store(folder: str | os.PathLike[str]) -> Path | None:
    """Keep compiled programs in ``folder`` (created private); None if it cannot be used.

    Not used (None) when the folder cannot be created or written, or when others may write to
    it (group- or world-writable): its entries are loaded as pickles.
    """
    folder = Path(folder)
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        mode = folder.stat().st_mode
    except OSError:
        return None
    if not os.access(folder, os.W_OK | os.X_OK) or mode & (stat.S_IWGRP | stat.S_IWOTH):
        return None
    _STORE[0] = folder
    return folder


def disable_export_store() -> None:
    """Stop using the store (later calls trace in this process, as :func:`jax.jit`)."""
    _STORE[0] = None


def export_store() -> Path | None:
    """The folder in use, or None."""
    return _STORE[0]


@functools.cache
def source_fingerprint() -> str:
    """SHA-256 of the contents of every ``.py`` file of the bayeslag package (sorted paths)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


@functools.cache
def host_fingerprint() -> str:
    """The host CPU as XLA's code generation sees it: model and instruction-set flags.

    From ``/proc/cpuinfo`` (its ``model name`` and ``flags`` lines) where there is one, else
    :func:`platform.processor` and :func:`platform.machine`.
    """
    import platform

    lines: set[str] = set()
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                name = line.split(":", 1)[0].strip()
                if name in ("model name", "flags", "Features", "CPU part"):
                    lines.add(line.strip())
    except OSError:
        pass
    lines.add(f"{platform.machine()} {platform.processor()}")
    return hashlib.sha256("\n".join(sorted(lines)).encode()).hexdigest()


def _key(name: str, static: tuple[Any, ...], treedef: Any, leaves: Sequence[Any]) -> str:
    import jaxlib

    h = hashlib.sha256()
    parts = [FORMAT, name, repr(static), str(treedef),
             repr([(tuple(np_shape(x)), str(np_dtype(x))) for x in leaves]),
             jax.__version__, jaxlib.__version__, jax.default_backend(),
             jax.devices()[0].client.platform_version,
             str(bool(jax.config.jax_enable_x64)), os.environ.get("XLA_FLAGS", ""),
             host_fingerprint(), source_fingerprint()]
    for p in parts:
        h.update(p.encode())
        h.update(b"\0")
    return h.hexdigest()[:40]


def np_shape(x: Any) -> tuple[int, ...]:
    return tuple(getattr(x, "shape", ()))


def np_dtype(x: Any) -> Any:
    import numpy as np

    return getattr(x, "dtype", None) or np.asarray(x).dtype


#: Age [s] after which a temporary file of a writer that was killed is removed.
STALE_TEMPORARY_S = 3600.0


def _evict(folder: Path) -> None:
    """Keep the newest :data:`MAX_ENTRIES` entries; remove the rest.

    Also removed: temporary files older than :data:`STALE_TEMPORARY_S` (a writer that was
    killed) and the ``.jaxexport`` entries of earlier bayeslag versions.
    """
    import time

    entries = sorted(folder.glob(f"*{SUFFIX}"), key=lambda p: p.stat().st_mtime)
    old = entries[:max(0, len(entries) - MAX_ENTRIES)] + list(folder.glob("*.jaxexport"))
    now = time.time()
    for p in folder.glob(".tmp-*.part"):
        with _suppress():
            if now - p.stat().st_mtime > STALE_TEMPORARY_S:
                old.append(p)
    for p in old:
        with _suppress():
            p.unlink()


class _suppress:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: Any) -> bool:
        return exc[0] is not None and issubclass(exc[0], OSError)


def read_entry(blob: bytes) -> tuple[bytes, Any, Any]:
    """(serialized executable, in_tree, out_tree) of an entry's bytes; ValueError if foreign.

    What ``jax.experimental.serialize_executable.deserialize_and_load`` takes.
    """
    fmt, serialized, in_tree, out_tree = pickle.loads(zlib.decompress(blob))
    if fmt != FORMAT:
        raise ValueError(f"foreign entry {fmt!r}")
    return serialized, in_tree, out_tree


def _load(path: Path) -> Any | None:
    """The stored program at ``path``, or None (absent; a corrupt or foreign entry is removed)."""
    from jax.experimental import serialize_executable

    try:
        blob = path.read_bytes()
    except OSError:
        return None
    try:
        compiled = serialize_executable.deserialize_and_load(*read_entry(blob))
    except Exception:  # a truncated, corrupt or foreign file: compile again
        with _suppress():
            path.unlink()
        return None
    with _suppress():
        os.utime(path)  # least recently used order
    return compiled


def _same_outputs(a: Any, b: Any) -> bool:
    import numpy as np

    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    return ta == tb and all(
        np.asarray(u).dtype == np.asarray(v).dtype
        and np.array_equal(np.asarray(u), np.asarray(v), equal_nan=True)
        for u, v in zip(la, lb, strict=True))


def _store(path: Path, compiled: Any, leaves: Sequence[Any], out: Any) -> None:
    """Write ``compiled`` to ``path`` if, read back, it gives ``out`` on ``leaves`` bit for bit.

    The check is needed: an executable that JAX itself read from its persistent cache
    serialises into one that fails when run (jaxlib 0.12: "Function ... not found"), and
    some programs do not serialise at all. Either way nothing is stored and later processes
    take JAX's path (tracing, then its cache).
    """
    from jax.experimental import serialize_executable

    try:
        serialized, in_tree, out_tree = serialize_executable.serialize(compiled)
        again = serialize_executable.deserialize_and_load(serialized, in_tree, out_tree)
        if not _same_outputs(again(*leaves), out):
            return
        blob = zlib.compress(pickle.dumps((FORMAT, serialized, in_tree, out_tree),
                                          protocol=pickle.HIGHEST_PROTOCOL), 1)
    except Exception:  # a program the backend cannot serialise: run it unstored
        return
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".part")
        with os.fdopen(fd, "wb") as fh:
            fh.write(blob)
        os.replace(tmp, path)
        _evict(path.parent)
    except OSError:  # a full or read-only disk: run without storing
        if tmp is not None:
            with _suppress():
                os.unlink(tmp)


def exported_jit(fn: Callable, static_argnums: tuple[int, ...] = ()) -> Callable:
    """:func:`jax.jit` of ``fn``, loaded from / stored in the store when one is enabled.

    ``fn``'s outputs must be a pytree of arrays whose tree structure pickles (tuples, lists,
    dicts, and named tuples defined at module level).
    """
    jitted = jax.jit(fn, static_argnums=static_argnums)
    memo: dict[Any, Any] = {}
    name = f"{fn.__module__}.{fn.__qualname__}"

    @functools.wraps(fn)
    def call(*args: Any) -> Any:
        folder = _STORE[0]
        if folder is None:
            return jitted(*args)
        static = tuple(args[i] for i in static_argnums)
        dynamic = tuple(a for i, a in enumerate(args) if i not in static_argnums)
        leaves, treedef = jax.tree_util.tree_flatten(dynamic)
        # in-process lookup on what the key is made of; the file's hash only on a miss
        local = (repr(static), treedef, bool(jax.config.jax_enable_x64),
                 tuple((np_shape(x), str(np_dtype(x))) for x in leaves))
        compiled = memo.get(local)
        if compiled is not None:
            return compiled(*leaves)
        key = _key(name, static, treedef, leaves)
        path = folder / f"{key}{SUFFIX}"
        compiled = _load(path) if path.is_file() else None
        if compiled is not None:
            try:
                out = compiled(*leaves)
            except jax.errors.JaxRuntimeError as exc:
                # an entry that loads but cannot run (jaxlib: "NOT_FOUND: Function ... not
                # found"): compiled again below; any other failure is the program's own
                if "not found" not in str(exc).lower():
                    raise
                with _suppress():
                    path.unlink()
            else:
                memo[local] = compiled
                return out

        def flat_fn(*flat: Any) -> Any:
            dyn = iter(jax.tree_util.tree_unflatten(treedef, flat))
            full = [args[i] if i in static_argnums else next(dyn) for i in range(len(args))]
            return fn(*full)

        # a program name of its own: JAX's persistent cache has no entry of it unless this
        # very program was stored before (an executable read from there does not store)
        flat_fn.__name__ = f"{fn.__name__}_{key[:12]}"
        compiled = memo[local] = jax.jit(flat_fn).lower(*leaves).compile()
        out = compiled(*leaves)
        _store(path, compiled, leaves, out)
        return out

    call.jitted = jitted  # type: ignore[attr-defined]
    call._cache_size = jitted._cache_size  # type: ignore[attr-defined]
    return call
