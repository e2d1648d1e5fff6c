"""The paper's simulation study as a chunked, resumable grid (arXiv:2412.16048 sec. III–IV).

The study crosses sources × statistics ("standard": the cards' numbers of events, "boosted":
``boost`` × more) × injections ("none": λ = 0, the limit study of Fig. 2; "injected": a lag
``injected_lambda`` under ``injected_model``, by default JP at Λ = E_P with H0 = 73, i.e.
λ = 34.62 s/TeV, for Figs. 3 and 4; the paper quotes 36 s/TeV, the H0 = 70 value) × blocks of
``chunk_size`` realisations. Only λ is free; the nuisances are the cards' fixed values (the
paper's set-up).

Two stages, each cut into chunks that are written atomically as they finish:

1. **grid** (one source × statistics × injection × block): simulate the block, then compute
   each realisation's exact L_S(μ) = −2 ln L_S and dL_S/dμ on a fixed dense grid in
   μ = λ κ_*(z) [s TeV^-I] (model-independent; :func:`bayeslag.frequentist.source_grid_profile`).
   Stored: ``DIR/chunks/grid/<key>.npz`` with ``values`` and ``derivatives`` (R, n_mu) float64.
2. **analysis** (statistics × injection × block, all sources): every card's results are derived
   from the C¹ cubic Hermite interpolants H_S of those grids, L(λ) = Σ_S H_S(λ κ_S), for each
   source and each combination (AGN = Mkn 501 + PKS 2155-304, GRB = GRB 190114C + GRB 090510,
   all): the frequentist λ_min and the limits L(λ_lim) = L_min + 3.84 (as
   :func:`bayeslag.frequentist.study_limits`), and the posterior of λ by quadrature — its 5 %
   and 95 % quantiles (the one-sided credible limits of :func:`bayeslag.inference.lambda_summary`),
   median and mean, and ln Z. Stored: ``DIR/chunks/analysis/<key>.npz``.

:func:`aggregate` turns the analysis chunks into tables (:class:`StudyTables`): Λ limits
[GeV, E_P] from both, ln B(reference vs card) = ln Z_ref − ln Z_card, and the likelihood-ratio
discrimination of the paper (sec. IV.C), Δ = L_card(λ_min) − L_ref(λ_min) with the significance
sign(Δ) √|Δ| (positive: the reference card, JP, fits better), per realisation.

Prior
-----
``prior="default"``: for each card and each source or combination, the uniform prior of
:func:`bayeslag.numpyro_models.default_lambda_prior` — λ uniform on ±w, w = 4 × (the lag that
moves the highest-energy photons of the most constraining source by one window length) /
|κ_*| of that source, rounded to 3 significant figures; the same prior as ``bayeslag fit``.
In μ of that source it is the same for every card, so for one source ln B is 0 up to the
rounding (|ln B| < 0.005). A number instead gives one half-width [s TeV^-I] for all cards.

Quadrature
----------
The combined posterior is narrow (boosted GRB 090510: σ_μ ≈ 1.7 s/TeV on a prior of ±124).
Pass 1 evaluates L on ``quadrature_points`` uniform nodes over the prior; the region where the
posterior exceeds e^-30 of its maximum (one node more on each side), joined with λ_min ± 8 ×
the distances to the 95 % limits, gets ``quadrature_points`` new uniform nodes (pass 2). The
density is integrated by the trapezoid rule, the CDF by the cumulative trapezoid and inverted
linearly. The μ grids are sinh-spaced on ±4.05 × the lag that moves the highest-energy
photons by one window (so that the default prior, ±4 × that up to rounding, lies inside), with
65 points (concentration 8) for sources with more than 1000 observed events (the AGNs: broad
likelihoods in μ; the grid costs ∝ events × points, and PKS 2155-304 dominates the study) and
513 points (concentration 6) for the others (the GRBs: short, steep light curves give the
narrowest likelihoods; GRB 190114C's template starts abruptly, so its L(μ) has many small steps
and converges slowly). Measured interpolation errors of −2 ln L, max over the region
L < L_min + 60 (within ±60 s/TeV of it), boosted, λ = 0 and the JP Planck lag (3 realisations
each): PKS 2155-304 (65 points) ≤ 2.3e-3, Mkn 501 (65) ≤ 5.8e-3, GRB 090510 (513) ≤ 2.4e-4,
GRB 190114C (513) ≤ 1.3e-2 (0.33 with 129 points at the injected lag). Posterior limits and
ln Z against the exact likelihood: tests/test_study.py.

Chunks, seeds and resuming
--------------------------
``DIR/config.json`` holds the configuration and its hash; a run on a directory made by another
configuration raises :class:`StudyConfigMismatch`, and every chunk file carries the hash too.
A chunk file is written to a temporary file in its directory and moved into place with
``os.replace``, so it is either complete or absent; a restarted run skips finished chunks. The
seed of a grid chunk is a hash of (seed, source, statistics, injection, block), independent of
the execution order; the last block simulates a full ``chunk_size`` and keeps the first rows
(simulate's realisation i depends only on the key and i), so all blocks share compiled shapes.
The results depend on ``chunk_size`` (it is part of the configuration).

Executors
---------
``"local"`` runs the chunks in this process; ``"dask"`` submits the same functions to a
dask.distributed cluster (a ``LocalCluster`` of ``n_workers`` when no ``address`` is given).
Workers only compute: the client process writes every file, so remote workers need no shared
file system. Both give bit-identical files (tests/test_study.py).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import logging
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag._internal.config import require_x64
from bayeslag._internal.jaxtools import chunked, sinh_grid
from bayeslag._internal.jsonio import atomic_open, atomic_savez, atomic_write_text, to_plain
from bayeslag._internal.rootfind import hermite_interpolant, profile_search
from bayeslag.cards import PAPER_MODELS, load
from bayeslag.frequentist import (
    DELTA_95,
    lambda_grid,
    lambda_result,
    mu_range,
    source_grid_profile,
)
from bayeslag.likelihood import EventData
from bayeslag.physics import (
    PLANCK_ENERGY_GEV,
    Cosmology,
    kappa_star,
    lambda_planck,
    scale_from_lambda,
)
from bayeslag.sources import load_source

__all__ = [
    "PAPER_MODELS",
    "PAPER_SOURCES",
    "StudyConfig",
    "StudyConfigMismatch",
    "StudyIncomplete",
    "StudyTables",
    "aggregate",
    "analysis_chunk",
    "chunk_events",
    "chunk_seed",
    "chunk_specs",
    "grid_chunk",
    "run_study",
    "source_mu_grid",
    "write_tables",
]

#: The six lag-redshift cards the paper analyses.
#: The paper's four simulated sources, by redshift.
PAPER_SOURCES = ("mkn501_magic2005", "pks2155_hess2006", "grb190114c_magic", "grb090510_lat")
#: The paper's combinations (sec. IV.C); kept where all their sources are in the study.
PAPER_COMBINATIONS = (("AGN", ("mkn501_magic2005", "pks2155_hess2006")),
                      ("GRB", ("grb190114c_magic", "grb090510_lat")))

#: Bump when the chunk contents or their meaning change (part of the configuration hash).
STUDY_FORMAT = 1
_STATISTICS = ("standard", "boosted")
_INJECTIONS = ("none", "injected")
# μ grids: half-width factor × mu_range (4 is the scan range; 4.05 holds the rounded prior)
_MU_SPAN = 4.05
_LAMBDA_SPAN = 4.0
_FEW_EVENTS = 1000  # sources with at most this many observed events get the finer μ grid
_GRID_COARSE = (65, 8.0)
_GRID_FINE = (513, 6.0)
_LAMBDA_GRID = (129, 8.0)  # λ scan grid of combinations (study_limits' default)
_INNER_BATCH = 25  # realisations per compiled call in stage 1 (memory ~ batch × events)
_TAIL_LOG = 30.0  # pass-2 region: posterior > e^-30 × its maximum


class StudyConfigMismatch(ValueError):
    """A study directory (or chunk) made by another configuration."""


class StudyIncomplete(RuntimeError):
    """Aggregating a study whose chunks are not all written."""


# ----------------------------------------------------------------------------------------------
# configuration


def _as_tuple(x: Any) -> tuple:
    return (x,) if isinstance(x, str) else tuple(x)


@dataclass(frozen=True)
class StudyConfig:
    """Everything that determines a study's numbers (frozen; hashed into its directory).

    Parameters
    ----------
    realizations : int
        Realisations per source, statistics and injection (the paper: 1000).
    statistics : tuple of {"standard", "boosted"}
        Statistics of the limit study (λ = 0).
    models : tuple of str
        Dispersion cards analysed (all of one order).
    sources : tuple of str
        Source cards simulated.
    seed : int
    chunk_size : int
        Realisations per chunk (part of the result: the chunk seeds depend on it).
    boost : float
        Factor on the cards' numbers of events for "boosted" (the paper: 10).
    injected_model : str
        Card of the injected lag.
    injected_lambda : float or None [s TeV^-I]
        Injected λ; None: Λ = E_P under ``injected_model`` at ``H0`` (34.62 s/TeV for JP, H0 = 73).
    injected_statistics : tuple of str
        Statistics simulated with the injected lag (the paper: boosted only); () for none.
    prior : "default" or float
        λ prior: "default" (module docstring) or one uniform half-width [s TeV^-I] for all cards.
    reference_model : str
        Card against which ln B and the likelihood ratio are computed (the paper: JP).
    H0 : float [km s^-1 Mpc^-1]
    Om0 : float
    grid_points : int or None
        Points of every source's μ grid; None: 129 or 513 by the number of events (module doc).
    quadrature_points : int
        Nodes of each of the two quadrature passes.
    combinations : tuple of (name, tuple of sources) or None
        None: the paper's AGN and GRB combinations where present, and "all" of the sources.
    mode : {"fixed", "poisson"}
        Event counts of the simulations (:func:`bayeslag.simulate.simulate`).
    """

    realizations: int = 1000
    statistics: tuple[str, ...] = _STATISTICS
    models: tuple[str, ...] = PAPER_MODELS
    sources: tuple[str, ...] = PAPER_SOURCES
    seed: int = 20260701
    chunk_size: int = 50
    boost: float = 10.0
    injected_model: str = "JP"
    injected_lambda: float | None = None
    injected_statistics: tuple[str, ...] = ("boosted",)
    prior: str | float = "default"
    reference_model: str = "JP"
    H0: float = 73.0
    Om0: float = 0.315
    grid_points: int | None = None
    quadrature_points: int = 2049
    combinations: tuple[tuple[str, tuple[str, ...]], ...] | None = None
    mode: str = "fixed"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("statistics", "models", "sources", "injected_statistics"):
            set_(self, name, _as_tuple(getattr(self, name)))
        if isinstance(self.realizations, bool) or int(self.realizations) != self.realizations \
                or self.realizations < 1:
            raise ValueError(f"realizations must be a positive integer, got "
                             f"{self.realizations!r}")
        if isinstance(self.chunk_size, bool) or int(self.chunk_size) != self.chunk_size \
                or self.chunk_size < 1:
            raise ValueError(f"chunk_size must be a positive integer, got {self.chunk_size!r}")
        set_(self, "realizations", int(self.realizations))
        set_(self, "chunk_size", int(self.chunk_size))
        set_(self, "seed", int(self.seed))
        for name in ("statistics", "injected_statistics"):
            bad = [s for s in getattr(self, name) if s not in _STATISTICS]
            if bad:
                raise ValueError(f"{name}: unknown statistics {bad}; expected "
                                 f"{list(_STATISTICS)}")
        if not self.statistics and not self.injected_statistics:
            raise ValueError("nothing to do: statistics and injected_statistics are both empty")
        if not self.sources or not self.models:
            raise ValueError("a study needs at least one source and one model")
        for name in ("statistics", "models", "sources", "injected_statistics"):
            values = getattr(self, name)
            if len(set(values)) != len(values):
                raise ValueError(f"{name} contains duplicates: {list(values)}")
        cards = [load(m) for m in (*self.models, self.injected_model)]  # KeyError if unknown
        set_(self, "models", tuple(c.name for c in cards[:-1]))
        set_(self, "injected_model", cards[-1].name)
        if len({c.order for c in cards[:-1]}) != 1:
            raise ValueError("all models of a study must share one order")
        set_(self, "sources", tuple(load_source(s).name for s in self.sources))
        if self.reference_model not in self.models:
            raise ValueError(f"reference_model {self.reference_model!r} is not among the "
                             f"models {list(self.models)}")
        if not (isinstance(self.boost, int | float) and math.isfinite(self.boost)
                and self.boost > 0):
            raise ValueError(f"boost must be a positive number, got {self.boost!r}")
        set_(self, "boost", float(self.boost))
        if self.prior != "default":
            if isinstance(self.prior, str) or not (math.isfinite(float(self.prior))
                                                   and float(self.prior) > 0):
                raise ValueError(f"prior must be 'default' or a positive half-width in "
                                 f"s TeV^-I, got {self.prior!r}")
            set_(self, "prior", float(self.prior))
        if self.injected_lambda is not None:
            set_(self, "injected_lambda", float(self.injected_lambda))
        if self.grid_points is not None and (int(self.grid_points) < 8):
            raise ValueError(f"grid_points must be ≥ 8, got {self.grid_points!r}")
        if int(self.quadrature_points) < 65:
            raise ValueError(f"quadrature_points must be ≥ 65, got {self.quadrature_points!r}")
        if self.mode not in ("fixed", "poisson"):
            raise ValueError(f"mode must be 'fixed' or 'poisson', got {self.mode!r}")
        set_(self, "H0", float(self.H0))
        set_(self, "Om0", float(self.Om0))
        Cosmology.flat(self.H0, self.Om0)  # validates
        combos: list[tuple[str, tuple[str, ...]]]
        if self.combinations is None:
            combos = [(n, s) for n, s in PAPER_COMBINATIONS if set(s) <= set(self.sources)]
            if len(self.sources) > 1:
                combos.append(("all", self.sources))
        else:
            combos = [(str(n), tuple(load_source(x).name for x in _as_tuple(s)))
                      for n, s in self.combinations]
            for n, s in combos:
                if not set(s) <= set(self.sources) or len(s) < 2:
                    raise ValueError(f"combination {n!r}: needs ≥ 2 of the study's sources, "
                                     f"got {list(s)}")
        names = [n for n, _ in combos]
        if len(set(names)) != len(names) or set(names) & set(self.sources):
            raise ValueError(f"combination names must be unique and differ from source names, "
                             f"got {names}")
        set_(self, "combinations", tuple((n, tuple(s)) for n, s in combos))

    # -- derived ---------------------------------------------------------------------------

    @property
    def order(self) -> int:
        """Order I of the analysed cards."""
        return load(self.models[0]).order

    @property
    def cosmology(self) -> Cosmology:
        return Cosmology.flat(self.H0, self.Om0)

    @property
    def lambda_injected(self) -> float:
        """The injected λ [s TeV^-I] (Λ = E_P under ``injected_model`` unless given)."""
        if self.injected_lambda is not None:
            return self.injected_lambda
        return lambda_planck(load(self.injected_model).order, self.H0)

    @property
    def num_blocks(self) -> int:
        return -(-self.realizations // self.chunk_size)

    @property
    def datasets(self) -> tuple[tuple[str, str], ...]:
        """(statistics, injection) pairs of the study."""
        return tuple([(s, "none") for s in self.statistics]
                     + [(s, "injected") for s in self.injected_statistics])

    @property
    def groups(self) -> tuple[tuple[str, tuple[str, ...]], ...]:
        """Every analysed data group: each source alone, then the combinations."""
        return tuple((s, (s,)) for s in self.sources) + tuple(self.combinations or ())

    def grid_spec(self, source: str) -> tuple[int, float]:
        """(points, concentration) of a source's μ grid."""
        if self.grid_points is not None:
            return int(self.grid_points), _GRID_FINE[1]
        card = load_source(source)
        return _GRID_FINE if card.num_events <= _FEW_EVENTS else _GRID_COARSE

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dictionary (with the derived injected λ and the format version)."""
        out = asdict(self)
        for k, v in out.items():
            if isinstance(v, tuple):
                out[k] = list(v)
        out["combinations"] = [[n, list(s)] for n, s in self.combinations or ()]
        out["lambda_injected"] = self.lambda_injected
        out["format"] = STUDY_FORMAT
        out["inner_batch"] = _INNER_BATCH
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StudyConfig:
        fields_ = {k: v for k, v in data.items()
                   if k not in ("lambda_injected", "format", "inner_batch", "hash")}
        if "combinations" in fields_:
            fields_["combinations"] = tuple((n, tuple(s)) for n, s in fields_["combinations"])
        return cls(**fields_)

    @property
    def hash(self) -> str:
        """SHA-256 (16 hex digits) of :meth:`to_dict` as canonical JSON."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------------------------
# chunk specifications (plain data: picklable, hashable into seeds)


def chunk_seed(seed: int, source: str, statistics: str, injection: str, block: int) -> int:
    """Deterministic simulation seed of one grid chunk (< 2^62; not the execution order)."""
    text = f"bayeslag.study/{seed}/{source}/{statistics}/{injection}/{block}"
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") >> 2


def _grid_key(statistics: str, injection: str, source: str, block: int) -> str:
    return f"{statistics}-{injection}-{source}-b{block:05d}"


def _analysis_key(statistics: str, injection: str, block: int) -> str:
    return f"{statistics}-{injection}-b{block:05d}"


def _block_rows(config: StudyConfig, block: int) -> int:
    return min(config.chunk_size, config.realizations - block * config.chunk_size)


def _grid_specs(config: StudyConfig) -> list[dict[str, Any]]:
    specs = []
    for stat, inj in config.datasets:
        for source in config.sources:
            num, conc = config.grid_spec(source)
            for b in range(config.num_blocks):
                specs.append({
                    "key": _grid_key(stat, inj, source, b), "source": source,
                    "boost": 1.0 if stat == "standard" else config.boost,
                    "model": config.injected_model if inj == "injected" else None,
                    "lam": config.lambda_injected if inj == "injected" else 0.0,
                    "seed": chunk_seed(config.seed, source, stat, inj, b),
                    "num_simulated": config.chunk_size, "num_kept": _block_rows(config, b),
                    "grid_points": num, "grid_concentration": conc,
                    "order": config.order, "H0": config.H0, "Om0": config.Om0,
                    "mode": config.mode,
                })
    return specs


def _kappas(config: StudyConfig) -> dict[str, dict[str, float]]:
    cosmo = config.cosmology
    return {m: {s: float(kappa_star(jnp.float64(load_source(s).redshift), load(m), None,
                                    cosmo))
                for s in config.sources} for m in config.models}


def _prior_half_width(config: StudyConfig, model: str, sources: Sequence[str]) -> float:
    if config.prior != "default":
        return float(config.prior)
    from bayeslag.numpyro_models import default_lambda_prior

    prior = default_lambda_prior(load(model), [load_source(s) for s in sources],
                                 config.cosmology)
    return float(prior.params["high"])


def _analysis_setup(config: StudyConfig) -> dict[str, Any]:
    """Per group and card: κ_S, the λ scan grid and the prior half-width (host side, once)."""
    kappa = _kappas(config)
    order = config.order
    groups = {}
    for name, members in config.groups:
        per_model = []
        for m in config.models:
            ks = [kappa[m][s] for s in members]
            if all(k == 0.0 for k in ks):
                raise ValueError(f"κ_* = 0 for every source of {name!r} under {m}")
            w = _prior_half_width(config, m, members)
            for s, k in zip(members, ks, strict=True):
                g_half = _MU_SPAN * mu_range(load_source(s), order)
                if w * abs(k) > g_half:
                    raise ValueError(
                        f"the λ prior ±{w:g} of {m} reaches μ = {w * abs(k):g} s TeV^-{order} "
                        f"for {s}, beyond its likelihood grid (±{g_half:g}); use a narrower "
                        "prior")
            if len(members) == 1:
                lam_grid = np.zeros(_LAMBDA_GRID[0])  # single sources are searched in μ
            else:
                lam_grid = np.asarray(lambda_grid([load_source(s) for s in members], ks, order,
                                                  num=_LAMBDA_GRID[0], span=_LAMBDA_SPAN,
                                                  concentration=_LAMBDA_GRID[1]))
            per_model.append((ks, lam_grid, w))
        groups[name] = {
            "sources": list(members),
            "kappa": np.asarray([p[0] for p in per_model], dtype=np.float64),  # (M, S)
            "lam_grid": np.asarray([p[1] for p in per_model], dtype=np.float64),  # (M, G)
            "half_width": np.asarray([p[2] for p in per_model], dtype=np.float64),  # (M,)
        }
    return {"models": list(config.models), "groups": groups, "kappa": kappa,
            "quadrature_points": int(config.quadrature_points), "order": order}


def chunk_specs(config: StudyConfig) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The study's (grid, analysis) chunk specifications: plain dicts, in a fixed order."""
    return _grid_specs(config), _analysis_specs(config)


def _analysis_specs(config: StudyConfig) -> list[dict[str, Any]]:
    setup = _analysis_setup(config)
    return [{"key": _analysis_key(stat, inj, b), "statistics": stat, "injection": inj,
             "block": b, "grid_keys": {s: _grid_key(stat, inj, s, b) for s in config.sources},
             **setup}
            for stat, inj in config.datasets for b in range(config.num_blocks)]


# ----------------------------------------------------------------------------------------------
# stage 1: simulation and exact likelihood grids


def source_mu_grid(source: str, order: int, num: int, concentration: float) -> np.ndarray:
    """The study's μ grid of a source: ±4.05 × :func:`bayeslag.frequentist.mu_range`, sinh
    spacing [s TeV^-I]."""
    return np.asarray(sinh_grid(_MU_SPAN * mu_range(load_source(source), order), num,
                                 concentration))


@cache
def _grid_fn(source: str, order: int) -> Callable:
    model = load_source(source).model()
    return jax.jit(jax.vmap(lambda d, g: source_grid_profile(d, model, order, g),
                            in_axes=(0, None)))


def chunk_events(spec: Mapping[str, Any]) -> EventData:
    """The simulated events of one grid chunk, EventData (R, N): the realisations behind its
    likelihood grids (e.g. to rerun a realisation with NUTS)."""
    from bayeslag.simulate import simulate

    cosmo = Cosmology.flat(spec["H0"], spec["Om0"])
    batch = simulate(int(spec["seed"]), spec["source"], spec["model"], float(spec["lam"]),
                     boost=float(spec["boost"]), num_realizations=int(spec["num_simulated"]),
                     mode=spec["mode"], cosmo=cosmo)
    keep = int(spec["num_kept"])
    return EventData(jnp.asarray(batch.time[:keep]), jnp.asarray(batch.energy[:keep]),
                     jnp.asarray(batch.mask[:keep]))


def grid_chunk(spec: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Stage 1 for one chunk: simulate, then L_S(μ) and dL_S/dμ on the μ grid (exact).

    Parameters
    ----------
    spec : mapping
        One entry of the study's grid specifications (source, boost, model, lam [s TeV^-I],
        seed, num_simulated, num_kept, grid_points, grid_concentration, order, H0, Om0, mode).

    Returns
    -------
    dict with ``grid`` (n_mu,) [s TeV^-I], ``values`` and ``derivatives`` (R, n_mu) float64
    [−2 ln L and its μ derivative], ``num_events`` (R,) and ``seconds`` (simulation, grid).
    """
    require_x64()
    t0 = time.perf_counter()
    data = chunk_events(spec)
    keep = int(spec["num_kept"])
    t1 = time.perf_counter()
    grid = source_mu_grid(spec["source"], int(spec["order"]), int(spec["grid_points"]),
                          float(spec["grid_concentration"]))
    fn = _grid_fn(spec["source"], int(spec["order"]))
    g = jnp.asarray(grid)
    values, derivs = chunked(lambda d: fn(d, g), (data,), keep,
                              min(_INNER_BATCH, int(spec["num_simulated"])))
    t2 = time.perf_counter()
    return {"grid": grid, "values": np.asarray(values, dtype=np.float64),
            "derivatives": np.asarray(derivs, dtype=np.float64),
            "num_events": np.asarray(np.sum(data.mask, axis=1), dtype=np.int64),
            "seconds": np.asarray([t1 - t0, t2 - t1])}


# ----------------------------------------------------------------------------------------------
# stage 2: every card from the interpolated grids


def _posterior(f: Callable, half_width: jax.Array, x_min: jax.Array, x_low: jax.Array,
               x_high: jax.Array, num: int) -> dict[str, jax.Array]:
    """Posterior of λ ∝ exp(−f/2) × U(−w, w) by two-pass trapezoid quadrature (module doc)."""
    x1 = jnp.linspace(-half_width, half_width, num)
    lp1 = -0.5 * jax.vmap(f)(x1)
    lp1 = jnp.where(jnp.isfinite(lp1), lp1, -jnp.inf)
    top = jnp.max(lp1)
    keep = lp1 > top - _TAIL_LOG
    idx = jnp.arange(num)
    first = jnp.maximum(jnp.min(jnp.where(keep, idx, num)) - 1, 0)
    last = jnp.minimum(jnp.max(jnp.where(keep, idx, -1)) + 1, num - 1)
    a, b = x1[first], x1[last]
    # the frequentist interval as a second guard (a posterior narrower than pass-1 nodes)
    a = jnp.minimum(a, jnp.where(jnp.isfinite(x_low), x_min - 8.0 * (x_min - x_low), a))
    b = jnp.maximum(b, jnp.where(jnp.isfinite(x_high), x_min + 8.0 * (x_high - x_min), b))
    a, b = jnp.maximum(a, -half_width), jnp.minimum(b, half_width)
    x = jnp.linspace(a, b, num)
    f2 = jax.vmap(f)(x)
    f_ref = jnp.min(jnp.where(jnp.isfinite(f2), f2, jnp.inf))
    dens = jnp.where(jnp.isfinite(f2), jnp.exp(-0.5 * (f2 - f_ref)), 0.0)
    h = (b - a) / (num - 1)
    seg = 0.5 * h * (dens[1:] + dens[:-1])
    mass = jnp.sum(seg)
    cdf = jnp.concatenate([jnp.zeros(1), jnp.cumsum(seg)]) / mass
    mean = jnp.sum(0.5 * h * (dens[1:] * x[1:] + dens[:-1] * x[:-1])) / mass
    log_z = -0.5 * f_ref + jnp.log(mass) - jnp.log(2.0 * half_width)
    q = jnp.interp(jnp.asarray([0.05, 0.5, 0.95]), cdf, x)
    edge = jnp.maximum(dens[0], dens[-1])  # posterior density at the pass-2 ends / max
    return {"post_lower95": q[0], "post_median": q[1], "post_upper95": q[2], "post_mean": mean,
            "log_evidence": log_z, "quad_low": a, "quad_high": b, "quad_edge_density": edge}


def _group_fn_impl(vals: tuple, ders: tuple, grids: tuple, kappas: jax.Array,
                   lam_grid: jax.Array, half_width: jax.Array, num: int
                   ) -> dict[str, jax.Array]:
    """All results of one realisation, one card and one group (single source or several)."""
    interps = [hermite_interpolant(g, v, d) for g, v, d in zip(grids, vals, ders, strict=True)]

    def f(lam):
        return sum((h(lam * kappas[i]) for i, h in enumerate(interps)), jnp.asarray(0.0))

    if len(interps) == 1:  # searched in μ on the exact grid values, then λ = μ/κ
        res = lambda_result(profile_search(interps[0], grids[0], DELTA_95, values=vals[0]),
                            kappas[0])
    else:
        res = profile_search(f, lam_grid, DELTA_95)
    out = {"lambda_min": res.x_min, "lambda_lim_low": res.x_low,
           "lambda_lim_high": res.x_high, "neg2logL_min": res.f_min,
           "at_edge": res.at_edge.astype(jnp.float64)}
    out.update(_posterior(f, half_width, res.x_min, res.x_low, res.x_high, num))
    return out


@cache
def _group_fn(num_sources: int, num: int) -> Callable:
    def per_card(vals, ders, grids, kappas, lam_grid, half_width):
        return _group_fn_impl(vals, ders, grids, kappas, lam_grid, half_width, num)

    # inner vmap over cards (κ, λ grid, prior), outer over realisations (the grids' values)
    cards = jax.vmap(per_card, in_axes=(None, None, None, 0, 0, 0))
    return jax.jit(jax.vmap(cards, in_axes=(0, 0, None, None, None, None)))


def analysis_chunk(spec: Mapping[str, Any], grids: Mapping[str, Mapping[str, np.ndarray]]
                   ) -> dict[str, np.ndarray]:
    """Stage 2 for one block: every card's results for each source and combination.

    Parameters
    ----------
    spec : mapping
        One analysis specification (groups with κ (M, S), λ scan grids, prior half-widths).
    grids : mapping source → the :func:`grid_chunk` result of this block

    Returns
    -------
    dict ``"<group>/<quantity>"`` → array (R, M) float64, M the models in ``spec["models"]``:
    lambda_min, lambda_lim_low, lambda_lim_high [s TeV^-I] (NaN: unbounded), neg2logL_min,
    at_edge, post_lower95, post_median, post_upper95, post_mean [s TeV^-I], log_evidence,
    quad_low, quad_high, quad_edge_density; and ``seconds``.
    """
    require_x64()
    t0 = time.perf_counter()
    out: dict[str, np.ndarray] = {}
    num = int(spec["quadrature_points"])
    for name, g in spec["groups"].items():
        members = g["sources"]
        fn = _group_fn(len(members), num)
        vals = tuple(jnp.asarray(grids[s]["values"]) for s in members)
        ders = tuple(jnp.asarray(grids[s]["derivatives"]) for s in members)
        mu = tuple(jnp.asarray(grids[s]["grid"]) for s in members)
        res = fn(vals, ders, mu, jnp.asarray(g["kappa"]), jnp.asarray(g["lam_grid"]),
                 jnp.asarray(g["half_width"]))
        for k, v in res.items():
            out[f"{name}/{k}"] = np.asarray(v, dtype=np.float64)
    out["seconds"] = np.asarray([time.perf_counter() - t0])
    return out


# ----------------------------------------------------------------------------------------------
# files


def _chunk_path(out_dir: Path, stage: str, key: str) -> Path:
    return out_dir / "chunks" / stage / f"{key}.npz"


def _load_chunk(path: Path, config_hash: str) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    found = str(data.pop("config_hash", np.asarray("")))
    if found != config_hash:
        raise StudyConfigMismatch(f"{path} was made by configuration {found}, not "
                                  f"{config_hash}; use a new directory")
    return data


def _prepare_dir(config: StudyConfig, out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "config.json"
    mine = {"hash": config.hash, **config.to_dict()}
    if path.exists():
        old = json.loads(path.read_text(encoding="utf-8"))
        if old.get("hash") != config.hash:
            diff = sorted(k for k in set(old) | set(mine) if old.get(k) != mine.get(k)
                          and k != "hash")
            raise StudyConfigMismatch(
                f"{out_dir} holds a study with another configuration (differs in "
                f"{', '.join(diff) or 'hash'}: existing {old.get('hash')}, requested "
                f"{config.hash}); use a new directory or the same configuration")
    else:
        atomic_write_text(path, json.dumps(mine, indent=2, sort_keys=True) + "\n")
    for stale in out_dir.glob("chunks/*/.*.tmp"):  # left by a killed run: never complete
        with contextlib.suppress(FileNotFoundError):
            stale.unlink()


# ----------------------------------------------------------------------------------------------
# executors


class _LocalExecutor:
    def map_unordered(self, fn: Callable, args: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        for i, a in enumerate(args):
            yield i, fn(*a)

    def close(self) -> None:
        pass


class _DaskExecutor:
    def __init__(self, address: str | None, n_workers: int, processes: bool) -> None:
        from distributed import Client, LocalCluster

        self._cluster = None
        if address is None:
            self._cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1,
                                         processes=processes, dashboard_address=None,
                                         silence_logs=logging.ERROR)
            self.client = Client(self._cluster)
        else:
            self.client = Client(address)

    def map_unordered(self, fn: Callable, args: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed

        futures = {}
        for i, a in enumerate(args):
            fut = self.client.submit(fn, *a, pure=False)
            futures[fut] = i
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
            fut.release()

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def _progress(total: float, desc: str, position: int, enabled: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, position=position, leave=position == 0,
                disable=not enabled, unit="", unit_scale=True, dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {percentage:3.0f}% [{elapsed}<{remaining}]")


# Progress is counted in estimated work, so that the ETA holds although chunks differ by ~100×
# in cost: a grid chunk costs ∝ rows × points × (events + 1500) (measured: ~46 ns per event and
# point for PKS 2155-304, plus ~70 µs per point and realisation of fixed cost, on 2 cores); an
# analysis chunk ≈ 0.5e6 such units per realisation (~1 s per 50 realisations).
_FIXED_EVENTS = 1500.0
_ANALYSIS_WORK = 0.5e6


def _grid_work(spec: Mapping[str, Any]) -> float:
    events = float(spec["boost"]) * load_source(spec["source"]).num_events
    return float(spec["num_simulated"]) * spec["grid_points"] * (events + _FIXED_EVENTS)


def _analysis_work(spec: Mapping[str, Any], config: StudyConfig) -> float:
    return _ANALYSIS_WORK * _block_rows(config, int(spec["block"]))


def run_study(config: StudyConfig, out_dir: str | Path, *, executor: str = "local",
              address: str | None = None, n_workers: int = 2, processes: bool = True,
              progress: bool = True) -> Path:
    """Run (or resume) a study into ``out_dir``; finished chunks are never recomputed.

    Parameters
    ----------
    config : StudyConfig
    out_dir : path
        The study directory (``config.json``, ``chunks/``, ``timings.json``).
    executor : {"local", "dask"}
    address : str, optional
        Scheduler address (``tcp://host:port``) for ``executor="dask"``; without one a
        LocalCluster of ``n_workers`` single-threaded workers is started and closed.
    n_workers : int
    processes : bool
        LocalCluster workers as processes (True; each compiles its own JAX code) or threads
        in this process (False; they share this process's compiled code).
    progress : bool
        tqdm bars for the whole study and the current stage (with their ETA).

    Returns
    -------
    Path of the study directory (pass it to :func:`aggregate`).

    Raises
    ------
    StudyConfigMismatch
        ``out_dir`` holds chunks of another configuration.
    """
    require_x64()
    if executor not in ("local", "dask"):
        raise ValueError(f"executor must be 'local' or 'dask', got {executor!r}")
    out = Path(out_dir)
    _prepare_dir(config, out)
    h = config.hash
    grid_specs = _grid_specs(config)
    analysis_specs = _analysis_specs(config)
    todo1 = [s for s in grid_specs if not _chunk_path(out, "grid", s["key"]).exists()]
    todo2 = [s for s in analysis_specs
             if not _chunk_path(out, "analysis", s["key"]).exists()]
    # finished chunks of another configuration: refuse, never mix
    for stage, specs in (("grid", grid_specs), ("analysis", analysis_specs)):
        for s in specs:
            p = _chunk_path(out, stage, s["key"])
            if p.exists():
                _check_hash(p, h)
    timings_path = out / "timings.json"
    timings = json.loads(timings_path.read_text()) if timings_path.exists() else {"runs": []}
    run_record: dict[str, Any] = {"executor": executor, "started": time.time(),
                                  "grid_chunks": len(todo1), "analysis_chunks": len(todo2)}
    ex: Any = _LocalExecutor() if executor == "local" else _DaskExecutor(address, n_workers,
                                                                         processes)
    work1 = [_grid_work(s) for s in todo1]
    work2 = [_analysis_work(s, config) for s in todo2]
    overall = _progress(sum(work1) + sum(work2), "study (work)", 0, progress)
    try:
        t0 = time.perf_counter()
        stage = _progress(sum(work1), f"1/2 simulate + likelihood grids ({len(todo1)} chunks)",
                          1, progress)
        sim_s = grid_s = 0.0
        for i, res in ex.map_unordered(grid_chunk, [(s,) for s in todo1]):
            sim_s += float(res["seconds"][0])
            grid_s += float(res["seconds"][1])
            atomic_savez(_chunk_path(out, "grid", todo1[i]["key"]),
                          {**res, "config_hash": np.asarray(h)})
            stage.update(work1[i])
            overall.update(work1[i])
        stage.close()
        t1 = time.perf_counter()
        stage = _progress(sum(work2), f"2/2 cards: limits, posteriors, ln Z ({len(todo2)} "
                          "chunks)", 1, progress)
        ana_s = 0.0

        def args_of(spec):
            return (spec, {s: _load_chunk(_chunk_path(out, "grid", k), h)
                           for s, k in spec["grid_keys"].items()})

        for i, res in ex.map_unordered(analysis_chunk, _LazyArgs(todo2, args_of)):
            ana_s += float(res["seconds"][0])
            atomic_savez(_chunk_path(out, "analysis", todo2[i]["key"]),
                          {**res, "config_hash": np.asarray(h)})
            stage.update(work2[i])
            overall.update(work2[i])
        stage.close()
        t2 = time.perf_counter()
    finally:
        overall.close()
        ex.close()
    run_record.update({"wall_grid_stage_s": t1 - t0, "wall_analysis_stage_s": t2 - t1,
                       "chunk_simulate_s": sim_s, "chunk_grid_s": grid_s,
                       "chunk_analysis_s": ana_s})
    timings["runs"].append(run_record)
    atomic_write_text(timings_path, json.dumps(timings, indent=2) + "\n")
    return out


class _LazyArgs(Sequence):
    """Arguments built on demand (stage 2 loads its four grid chunks only when submitted)."""

    def __init__(self, specs: Sequence[Mapping[str, Any]], build: Callable) -> None:
        self._specs, self._build = specs, build

    def __len__(self) -> int:
        return len(self._specs)

    def __getitem__(self, i):  # type: ignore[override]
        return self._build(self._specs[i])


def _check_hash(path: Path, config_hash: str) -> None:
    with np.load(path, allow_pickle=False) as z:
        found = str(z["config_hash"]) if "config_hash" in z.files else ""
    if found != config_hash:
        raise StudyConfigMismatch(f"{path} was made by configuration {found}, not "
                                  f"{config_hash}; use a new directory")


# ----------------------------------------------------------------------------------------------
# aggregation


@dataclass(frozen=True)
class StudyTables:
    """What a study produced, ready for figures and reports.

    Attributes
    ----------
    config : dict
        The configuration (with its hash).
    rows : list of dict
        One row per (injection, statistics, data = source or combination, model): medians and
        16/84 % percentiles over realisations of the frequentist and Bayesian λ limits and Λ
        limits [GeV, E_P], λ_min, the posterior median, ln B(reference vs model) and the
        likelihood-ratio significance. Keys are documented in :func:`aggregate`.
    per_realization : dict
        ``"<injection>/<statistics>/<data>/<model>/<quantity>"`` → array (R,).
    kappa : dict
        κ_*(z) per model and source.
    """

    config: dict[str, Any]
    rows: list[dict[str, Any]]
    per_realization: dict[str, np.ndarray] = field(repr=False)
    kappa: dict[str, dict[str, float]]

    def select(self, **where: Any) -> list[dict[str, Any]]:
        """Rows whose fields equal the given values, e.g. ``select(model="JP", data="all")``."""
        return [r for r in self.rows if all(r.get(k) == v for k, v in where.items())]


def _band(x: np.ndarray) -> tuple[float, float, float, float]:
    """16 %, 50 %, 84 % percentiles of the finite values and the non-finite fraction."""
    x = np.asarray(x, dtype=np.float64)
    finite = x[np.isfinite(x)]
    if not finite.size:
        return math.nan, math.nan, math.nan, 1.0
    q = np.percentile(finite, [16, 50, 84])
    return float(q[0]), float(q[1]), float(q[2]), float(1 - finite.size / x.size)


def _scale(lam: np.ndarray, positive: bool, order: int, H0: float) -> np.ndarray:
    """Λ [GeV] = (H0 |λ|)^(-1/I) where λ has the given sign; NaN elsewhere (no limit)."""
    lam = np.asarray(lam, dtype=np.float64)
    ok = np.isfinite(lam) & ((lam > 0) if positive else (lam < 0))
    safe = np.where(ok, np.abs(lam), 1.0)
    return np.where(ok, np.asarray(scale_from_lambda(jnp.asarray(safe), order, H0)), np.nan)


def _load_all(out: Path, config: StudyConfig, stage: str, keys: Sequence[str]
              ) -> list[dict[str, np.ndarray]]:
    paths = [_chunk_path(out, stage, k) for k in keys]
    missing = [p for p in paths if not p.exists()]
    if missing:
        raise StudyIncomplete(f"{len(missing)} of {len(paths)} {stage} chunks missing in {out} "
                              f"(first: {missing[0].name}); run run_study with the same "
                              "configuration to finish it")
    return [_load_chunk(p, config.hash) for p in paths]


def aggregate(out_dir: str | Path) -> StudyTables:
    """Tables of a finished study directory (no JAX: cheap).

    Row keys: ``injection``, ``statistics``, ``data`` (source or combination name), ``kind``
    ("source" or "combination"), ``model``, ``num_realizations``, ``lambda_injected``; for each
    quantity Q below ``Q_q16``, ``Q_median``, ``Q_q84`` and ``Q_unbounded_fraction`` (NaN or no
    limit of that sign):

    * frequentist: ``lambda_min``, ``lambda_lim_low``, ``lambda_lim_high`` [s TeV^-I],
      ``Lambda_subluminal_GeV`` / ``_EP`` (from λ_lim,high > 0), ``Lambda_superluminal_GeV`` /
      ``_EP`` (from λ_lim,low < 0);
    * Bayesian: ``post_lower95``, ``post_upper95``, ``post_median`` [s TeV^-I],
      ``Lambda_bayes_subluminal_GeV`` / ``_EP`` (95 % quantile > 0),
      ``Lambda_bayes_superluminal_GeV`` / ``_EP`` (5 % quantile < 0), ``log_evidence``;
    * against ``reference_model`` (JP): ``ln_B`` = ln Z_ref − ln Z_model (positive favours the
      reference), ``lr_delta`` = L_model(λ_min) − L_ref(λ_min) in −2 ln L and
      ``lr_significance`` = sign(Δ) √|Δ| [σ]; with ``lr_significance_ge3_fraction``,
      ``lr_significance_ge5_fraction`` and ``ln_B_gt0_fraction``.
    """
    out = Path(out_dir)
    cfg_path = out / "config.json"
    if not cfg_path.exists():
        raise FileNotFoundError(f"{cfg_path} not found: not a study directory")
    stored = json.loads(cfg_path.read_text(encoding="utf-8"))
    config = StudyConfig.from_dict(stored)
    if config.hash != stored.get("hash"):
        raise StudyConfigMismatch(f"{cfg_path}: stored hash {stored.get('hash')} does not match "
                                  f"its configuration ({config.hash})")
    order, H0 = config.order, config.H0
    models = list(config.models)
    ref = models.index(config.reference_model)
    kappa = _kappas(config)
    rows: list[dict[str, Any]] = []
    per: dict[str, np.ndarray] = {}
    for stat, inj in config.datasets:
        chunks = _load_all(out, config, "analysis",
                           [_analysis_key(stat, inj, b) for b in range(config.num_blocks)])
        for name, members in config.groups:
            res = {q: np.concatenate([c[f"{name}/{q}"] for c in chunks])
                   for q in ("lambda_min", "lambda_lim_low", "lambda_lim_high", "neg2logL_min",
                             "post_lower95", "post_median", "post_upper95", "post_mean",
                             "log_evidence", "at_edge", "quad_edge_density")}
            for j, m in enumerate(models):
                q = {k: v[:, j] for k, v in res.items()}
                q["Lambda_subluminal_GeV"] = _scale(q["lambda_lim_high"], True, order, H0)
                q["Lambda_superluminal_GeV"] = _scale(q["lambda_lim_low"], False, order, H0)
                q["Lambda_bayes_subluminal_GeV"] = _scale(q["post_upper95"], True, order, H0)
                q["Lambda_bayes_superluminal_GeV"] = _scale(q["post_lower95"], False, order,
                                                            H0)
                for k in ("Lambda_subluminal", "Lambda_superluminal",
                          "Lambda_bayes_subluminal", "Lambda_bayes_superluminal"):
                    q[f"{k}_EP"] = q[f"{k}_GeV"] / PLANCK_ENERGY_GEV
                q["ln_B"] = res["log_evidence"][:, ref] - q["log_evidence"]
                q["lr_delta"] = q["neg2logL_min"] - res["neg2logL_min"][:, ref]
                q["lr_significance"] = np.sign(q["lr_delta"]) * np.sqrt(np.abs(q["lr_delta"]))
                row: dict[str, Any] = {
                    "injection": inj, "statistics": stat, "data": name,
                    "kind": "source" if len(members) == 1 else "combination",
                    "sources": "+".join(members), "model": m,
                    "num_realizations": int(q["lambda_min"].size),
                    "lambda_injected": config.lambda_injected if inj == "injected" else 0.0,
                    "injected_model": config.injected_model if inj == "injected" else "",
                    "boost": 1.0 if stat == "standard" else config.boost,
                }
                for k in ("lambda_min", "lambda_lim_low", "lambda_lim_high",
                          "Lambda_subluminal_GeV", "Lambda_superluminal_GeV",
                          "Lambda_subluminal_EP", "Lambda_superluminal_EP",
                          "post_lower95", "post_median", "post_upper95", "post_mean",
                          "Lambda_bayes_subluminal_GeV", "Lambda_bayes_superluminal_GeV",
                          "Lambda_bayes_subluminal_EP", "Lambda_bayes_superluminal_EP",
                          "log_evidence", "ln_B", "lr_delta", "lr_significance"):
                    lo, med, hi, unb = _band(q[k])
                    row[f"{k}_q16"], row[f"{k}_median"], row[f"{k}_q84"] = lo, med, hi
                    row[f"{k}_unbounded_fraction"] = unb
                sig, lnb = q["lr_significance"], q["ln_B"]
                row["lr_significance_ge3_fraction"] = float(np.mean(sig >= 3))
                row["lr_significance_ge5_fraction"] = float(np.mean(sig >= 5))
                row["ln_B_gt0_fraction"] = float(np.mean(lnb > 0))
                row["minimum_at_edge_fraction"] = float(np.mean(q["at_edge"] > 0))
                row["quadrature_edge_density_max"] = float(np.max(q["quad_edge_density"]))
                rows.append(row)
                for k, v in q.items():
                    per[f"{inj}/{stat}/{name}/{m}/{k}"] = np.asarray(v)
    return StudyTables(config={"hash": config.hash, **config.to_dict()}, rows=rows,
                       per_realization=per, kappa=kappa)


def write_tables(tables: StudyTables, out_dir: str | Path, stem: str = "study") -> list[Path]:
    """Write ``<stem>_summary.csv``, ``<stem>_summary.json`` (rows, configuration, κ; NaN as
    null) and ``<stem>_per_realization.npz``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / f"{stem}_summary.csv"
    keys: list[str] = []
    for r in tables.rows:
        keys.extend(k for k in r if k not in keys)
    with atomic_open(csv_path, "w") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in tables.rows:
            w.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else
                            repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    json_path = out / f"{stem}_summary.json"
    doc = {"config": tables.config, "kappa_star": tables.kappa,
           "rows": [{k: to_plain(v, nonfinite_as_none=True) for k, v in r.items()}
                    for r in tables.rows]}
    atomic_write_text(json_path, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    npz_path = out / f"{stem}_per_realization.npz"
    atomic_savez(npz_path, tables.per_realization)
    return [csv_path, json_path, npz_path]
