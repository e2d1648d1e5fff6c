"""Sampler settings shared by the NUTS driver and the DataTree it returns."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["POINTWISE_LIMIT", "SamplerConfig"]

#: Above this many (draws × events) the log_likelihood group holds per-source totals.
POINTWISE_LIMIT = 20_000_000


@dataclass(frozen=True)
class SamplerConfig:
    """NUTS settings (hashable: one compiled chain function per model and config).

    ``precondition``: sample in whitened coordinates u, z = z₀ + L u with L Lᵀ the inverse
    Hessian of the potential at the initial point z₀ (see :func:`bayeslag.inference.sample`).
    """

    num_warmup: int = 1000
    num_samples: int = 1000
    num_chains: int = 4
    chain_method: str = "sequential"
    target_accept_prob: float = 0.8
    max_tree_depth: int = 10
    dense_mass: bool = True
    progress: bool = False
    forward_mode: bool = False
    precondition: bool = False
