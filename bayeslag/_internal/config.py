"""The one place where bayeslag turns on float64 in JAX, and the check its entry points run."""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)


class Float64Error(RuntimeError):
    """Raised when a public entry point finds JAX running in float32."""


def require_x64() -> None:
    """Fail clearly if JAX's float64 mode has been switched off after import.

    Timing lags of ~1e-3 s on windows of ~1e3 s and log-likelihood differences of 3.84 on
    sums of ~1e5 terms need float64: float32 gives silently wrong limits.
    """
    if not jax.config.read("jax_enable_x64"):
        raise Float64Error(
            "bayeslag needs JAX in float64 mode, but jax_enable_x64 is off; "
            "do not disable it after importing bayeslag "
            "(or call jax.config.update('jax_enable_x64', True))."
        )
