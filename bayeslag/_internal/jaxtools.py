"""Small JAX helpers shared by the layers: PRNG keys, chunked batches, grids."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["as_key", "chunked", "int_seed", "seed_int", "sinh_grid"]


def int_seed(rng_key: Any) -> int | None:
    """The int seed ``rng_key`` is, or None when it is a key (typed or raw data)."""
    if isinstance(rng_key, int | np.integer) and not isinstance(rng_key, bool):
        return int(rng_key)
    return None


def as_key(rng_key: Any) -> jax.Array:
    """A typed PRNG key from an int seed, a typed key or raw uint32 key data."""
    seed = int_seed(rng_key)
    if seed is not None:
        return jax.random.key(seed)
    dtype = getattr(rng_key, "dtype", None)
    if dtype is not None and jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key):
        return rng_key
    return jax.random.wrap_key_data(jnp.asarray(rng_key, dtype=jnp.uint32))


def seed_int(rng_key: Any) -> int:
    """A deterministic non-negative int from an int seed or a key (for NumPy generators)."""
    seed = int_seed(rng_key)
    if seed is not None:
        return seed
    data = np.asarray(jax.random.key_data(rng_key) if jax.dtypes.issubdtype(
        getattr(rng_key, "dtype", np.float64), jax.dtypes.prng_key) else rng_key)
    return int(np.sum(data.astype(np.uint64) * np.arange(1, data.size + 1, dtype=np.uint64))
               % (2 ** 63))


def chunked(fn: Callable, args: tuple, num: int, chunk_size: int) -> Any:
    """Apply a jitted, vmapped ``fn`` to leading-axis chunks of ``args`` and concatenate.

    The last chunk is padded (by repeating its last row) so that every call has one shape and
    one compilation serves all chunks; the padding is cut from the result.
    """
    outs = []
    for start in range(0, num, chunk_size):
        stop = min(start + chunk_size, num)
        sl = jax.tree_util.tree_map(lambda x, a=start, b=stop: x[a:b], args)
        if stop - start < chunk_size:  # pad the last chunk: one compiled shape for all chunks
            pad = chunk_size - (stop - start)
            sl = jax.tree_util.tree_map(
                lambda x, p=pad: jnp.concatenate([x, jnp.repeat(x[-1:], p, axis=0)]), sl)
        out = fn(*sl)
        outs.append(jax.tree_util.tree_map(lambda x, n=stop - start: np.asarray(x)[:n], out))
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *outs)


def sinh_grid(half_width: float, num: int, concentration: float) -> jax.Array:
    """Symmetric grid on [−w, w], dense near 0: x = w sinh(c u)/sinh(c), u uniform in [−1, 1]."""
    u = np.linspace(-1.0, 1.0, num)
    return jnp.asarray(half_width * np.sinh(concentration * u) / np.sinh(concentration))
