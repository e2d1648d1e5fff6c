"""The store of compiled programs that lets a second command skip tracing and compiling.

The store is process-wide; each test enables it in its own folder and disables it after.
A "second process" is imitated by a fresh wrapper (no in-memory program), which must load the
stored file instead of tracing: the traced function counts its calls to prove it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bayeslag._internal import exported as ex
from bayeslag._internal.rootfind import ProfileResult

TRACES: list[int] = []


def _fn(x, n, y):
    TRACES.append(n)  # runs only when JAX traces it
    s = jnp.sum(x ** n) + y["b"]
    return ProfileResult(x_min=s, f_min=2 * s, x_low=s - 1, x_high=s + 1,
                         curvature=jnp.asarray(float(n)), at_edge=s > 0), x * y["a"]


@pytest.fixture
def store(tmp_path):
    folder = ex.enable_export_store(tmp_path / "store")
    yield folder
    ex.disable_export_store()


def _args(size=5):
    x = jnp.linspace(0.0, 1.0, size)
    return x, 3, {"a": jnp.asarray(2.0), "b": jnp.asarray(0.5)}


def _same(a, b):
    for u, v in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(u), np.asarray(v))
    assert jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b)


def test_without_a_store_it_is_jit():
    assert ex.export_store() is None
    f = ex.exported_jit(_fn, static_argnums=(1,))
    _same(f(*_args()), jax.jit(_fn, static_argnums=(1,))(*_args()))


def test_second_process_reads_the_stored_program(store):
    first = ex.exported_jit(_fn, static_argnums=(1,))
    want = jax.jit(_fn, static_argnums=(1,))(*_args())
    _same(first(*_args()), want)  # the named tuple comes back as itself
    files = list(store.glob(f"*{ex.SUFFIX}"))
    assert len(files) == 1
    TRACES.clear()
    second = ex.exported_jit(_fn, static_argnums=(1,))
    _same(second(*_args()), want)
    assert TRACES == []  # loaded, not traced again
    # other values of the same shapes: the same program, other numbers
    x, n, y = _args()
    _same(second(x + 1.0, n, y), jax.jit(_fn, static_argnums=(1,))(x + 1.0, n, y))


def test_new_shapes_static_values_and_structures_get_their_own_entries(store):
    f = ex.exported_jit(_fn, static_argnums=(1,))
    f(*_args(5))
    f(*_args(7))                       # another shape
    x, _, y = _args(5)
    f(x, 2, y)                         # another static argument
    out = f(x, 4, {"a": jnp.asarray(2.0), "b": jnp.asarray(0.5, dtype=jnp.float32)})  # dtype
    assert len(list(store.glob(f"*{ex.SUFFIX}"))) == 4
    _same(out, jax.jit(_fn, static_argnums=(1,))(
        x, 4, {"a": jnp.asarray(2.0), "b": jnp.asarray(0.5, dtype=jnp.float32)}))


def test_a_corrupt_entry_is_compiled_again(store):
    ex.exported_jit(_fn, static_argnums=(1,))(*_args())
    (path,) = store.glob(f"*{ex.SUFFIX}")
    path.write_bytes(b"not a program")
    fresh = ex.exported_jit(_fn, static_argnums=(1,))
    _same(fresh(*_args()), jax.jit(_fn, static_argnums=(1,))(*_args()))
    assert path.read_bytes() != b"not a program"
    assert not list(store.glob(".tmp-*"))  # no temporary file left behind


def test_the_store_keeps_at_most_max_entries(store, monkeypatch):
    monkeypatch.setattr(ex, "MAX_ENTRIES", 2)
    f = ex.exported_jit(_fn, static_argnums=(1,))
    for size in (3, 4, 5, 6):
        f(*_args(size))
    assert len(list(store.glob(f"*{ex.SUFFIX}"))) == 2


@pytest.mark.parametrize("fingerprint", ["source_fingerprint", "host_fingerprint"])
def test_the_key_holds_the_sources_and_the_host_cpu(store, monkeypatch, fingerprint):
    """Other bayeslag sources (an edited checkout, another version) never reuse a program, and
    a cache folder shared by two machines never hands one the other's machine code."""
    f = ex.exported_jit(_fn, static_argnums=(1,))
    f(*_args())
    monkeypatch.setattr(ex, fingerprint, lambda: "another checkout or CPU")
    ex.exported_jit(_fn, static_argnums=(1,))(*_args())
    assert len(list(store.glob(f"*{ex.SUFFIX}"))) == 2


def test_an_entry_that_does_not_reproduce_is_not_stored(store, monkeypatch):
    """An executable whose read-back copy gives other numbers (JAX's own cache hands out
    such ones) is used in this process but never written."""
    from jax.experimental import serialize_executable

    real = serialize_executable.deserialize_and_load

    def other_numbers(*a, **k):
        again = real(*a, **k)
        return lambda *leaves: jax.tree_util.tree_map(lambda v: v + 1, again(*leaves))

    monkeypatch.setattr(serialize_executable, "deserialize_and_load", other_numbers)
    f = ex.exported_jit(_fn, static_argnums=(1,))
    _same(f(*_args()), jax.jit(_fn, static_argnums=(1,))(*_args()))
    assert not list(store.glob(f"*{ex.SUFFIX}"))
    assert not list(store.glob(".tmp-*"))


def test_an_entry_that_loads_but_fails_to_run_is_replaced(store, monkeypatch):
    from jax.experimental import serialize_executable

    ex.exported_jit(_fn, static_argnums=(1,))(*_args())
    (path,) = store.glob(f"*{ex.SUFFIX}")
    real = serialize_executable.deserialize_and_load
    calls = []

    def broken_once(*a, **k):
        calls.append(1)
        if len(calls) > 1:  # the round-trip check of the new entry: the real one
            return real(*a, **k)

        def run(*leaves):
            raise jax.errors.JaxRuntimeError("NOT_FOUND: Function fusion not found")
        return run

    monkeypatch.setattr(serialize_executable, "deserialize_and_load", broken_once)
    TRACES.clear()
    fresh = ex.exported_jit(_fn, static_argnums=(1,))
    _same(fresh(*_args()), jax.jit(_fn, static_argnums=(1,))(*_args()))
    assert TRACES  # compiled again
    assert path.is_file() and len(calls) == 2  # and stored again


def test_another_runtime_error_of_a_stored_program_is_raised_and_the_entry_kept(store,
                                                                               monkeypatch):
    from jax.experimental import serialize_executable

    ex.exported_jit(_fn, static_argnums=(1,))(*_args())
    (path,) = store.glob(f"*{ex.SUFFIX}")

    def out_of_memory(*a, **k):
        def run(*leaves):
            raise jax.errors.JaxRuntimeError("RESOURCE_EXHAUSTED: out of memory")
        return run

    monkeypatch.setattr(serialize_executable, "deserialize_and_load", out_of_memory)
    with pytest.raises(jax.errors.JaxRuntimeError, match="RESOURCE_EXHAUSTED"):
        ex.exported_jit(_fn, static_argnums=(1,))(*_args())
    assert path.is_file()


def test_stale_temporaries_and_old_format_entries_are_removed(store, monkeypatch):
    import os
    import time

    old_tmp = store / ".tmp-abc.part"
    old_tmp.write_bytes(b"half")
    past = time.time() - 2 * ex.STALE_TEMPORARY_S
    os.utime(old_tmp, (past, past))
    fresh_tmp = store / ".tmp-def.part"  # a writer that may still be running
    fresh_tmp.write_bytes(b"half")
    legacy = store / ("0" * 40 + ".jaxexport")
    legacy.write_bytes(b"StableHLO of an earlier version")
    ex.exported_jit(_fn, static_argnums=(1,))(*_args())  # stores an entry: evicts
    assert not old_tmp.exists() and not legacy.exists() and fresh_tmp.exists()
    assert len(list(store.glob(f"*{ex.SUFFIX}"))) == 1


def test_a_folder_others_may_write_is_not_used(tmp_path):
    folder = tmp_path / "shared"
    folder.mkdir()
    folder.chmod(0o777)
    assert ex.enable_export_store(folder) is None
    assert ex.export_store() is None


def test_an_unwritable_folder_leaves_the_store_off(tmp_path):
    (tmp_path / "file").write_text("x")
    assert ex.enable_export_store(tmp_path / "file" / "sub") is None
    assert ex.export_store() is None


@pytest.mark.slow  # two compilations of the profile search (~30-60 s): run by .ci/run
def test_limits_through_the_store_equal_limits_without_it(tmp_path, monkeypatch):
    """The stored limit search gives the numbers of the plain one, bit for bit: freshly
    compiled, and loaded from its file by a new wrapper (a second process's path)."""
    from bayeslag import frequentist
    from bayeslag.likelihood import EventData
    from bayeslag.simulate import simulate

    batch = simulate(5, "grb090510_lat", "JP", 0.0, num_realizations=1)
    data = EventData(*(jnp.asarray(x[0]) for x in (batch.time, batch.energy, batch.mask)))
    plain = frequentist.lag_limits_many([(data, "grb090510_lat")], ["JP", "DSR2"])
    ex.enable_export_store(tmp_path / "store")
    try:
        stored = frequentist.lag_limits_many([(data, "grb090510_lat")], ["JP", "DSR2"])
        assert list((tmp_path / "store").glob(f"*{ex.SUFFIX}"))
        # a miss would compile and store again
        monkeypatch.setattr(ex, "_store", lambda *a: pytest.fail("compiled, not loaded"))
        monkeypatch.setattr(frequentist, "_source_profile_jit", ex.exported_jit(
            frequentist._source_profile_values, static_argnums=(2,)))
        loaded = frequentist.lag_limits_many([(data, "grb090510_lat")], ["JP", "DSR2"])
    finally:
        ex.disable_export_store()
    assert [r.to_dict() for r in stored] == [r.to_dict() for r in plain]
    assert [r.to_dict() for r in loaded] == [r.to_dict() for r in plain]
