"""Batched event simulation from a source card and a lag (paper sec. III.A; PHYSICS.md).

Each realisation is a list of photons (t, E) inside the card's window [t_min, t_max] ×
[e_min, e_max] that follows exactly the mixture density of the likelihood (paper eq.
realistic_pdf)::

    p(t, E | λ) = w_s Γ_s(E) C(t − Δt(E)) / N_s(λ) + Σ_k w_k Γ_k(E) / (t_max − t_min)

How
---
* Every event's class (signal, or background k) is drawn i.i.d. categorical with the card's
  fractions, so the slots of a realisation are exchangeable (any subset is a fair sample).
* Background events: time uniform on the window, energy from their own spectrum.
* Signal events: candidates are drawn with emission times from the template restricted to the
  extended window [t_min − max Δt, t_max − min Δt] (extremes over the energy window) and
  energies from the spectrum; the observed time is emission time + :func:`bayeslag.physics.delay`
  (the one delay function of the package), and only candidates observed inside the window are
  kept. That gives exactly Γ_s(E) C(t − Δt(E)) on the window. The first n_s accepted
  candidates (in draw order) fill the signal slots.
* A source-intrinsic lag τ (PHYSICS.md, "Source-intrinsic lags") adds Δt_int(E) =
  (1+z) τ ((E(1+z))^I − (E_ref(1+z))^I), which is the propagation delay at μ_int =
  :func:`bayeslag.physics.intrinsic_mu` (same order I): the kernel runs with the total
  μ = λκ_* + μ_int, as λ + μ_int/κ_* with κ_* (κ_* ≠ 0) or as μ with κ = 1 (κ_* = 0, e.g. no
  dispersion model). τ = 0 runs exactly the code of a simulation without it.
* Sizes: the number of candidates comes from the acceptance probability (quadrature of
  N_s(λ)) and binomial quantiles, and each background's draws from a binomial quantile of
  its class count, so that a shortfall has probability ~1e-9 per realisation. A short
  realisation is redrawn with twice the draws (same key, so the same classes; fresh
  candidate and background keys), which keeps the result exact: the accepted candidates are
  i.i.d. from the target whatever the acceptance pattern was, and the j-th event of a class
  takes the j-th draw of that class.
* Realisations are independent: realisation i uses ``fold_in(key, i)`` (threefry keys), so in
  ``"fixed"`` mode realisation i does not depend on how many are drawn. ``"poisson"`` counts
  are drawn on the host (numpy's exact sampler seeded from the key; count i is the i-th draw
  of one stream), then the lists are padded to a multiple of 256. One ``jax.jit`` per
  shape (slots, candidates, background draws) and card structure; the values of the card, λ
  and κ_* are traced, so other values reuse the compiled code. Realisations are mapped with
  ``lax.map`` (one at a time on CPU, vmapped chunks on accelerators).
* Slots are not sorted by time (the likelihood needs no order; a sort would cost a third of
  the run time); :meth:`SimulatedBatch.event_list` and :meth:`SimulatedBatch.to_event_list`
  sort by time. Padding slots (``"poisson"`` mode) sit at the end with ``mask = False``,
  ``component = -1``, time t_max and energy e_min (finite values, so a masked likelihood has
  finite gradients).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from scipy import stats

from bayeslag import cards
from bayeslag._internal.config import require_x64
from bayeslag._internal.jaxtools import as_key, int_seed
from bayeslag.cards import DispersionCard
from bayeslag.physics import DEFAULT_COSMOLOGY, Cosmology, delay, intrinsic_mu, kappa_star
from bayeslag.sources import SourceCard, SourceModel, choose, load_source
from bayeslag.sources.pulsar import check_H0

#: Most events (all realisations) one :func:`simulate` call makes: XLA indexes with int32.
MAX_BATCH_EVENTS = 2**31 - 1
#: Least fraction of the signal that must arrive inside the window (draws are by rejection).
MIN_ACCEPTANCE = 1e-6

__all__ = ["SimulatedBatch", "emission_window", "signal_acceptance", "simulate"]

# Independent random streams of one realisation (jax.random.fold_in data).
_STREAM_COUNT = 0
_STREAM_LABEL = 1
_STREAM_SIGNAL = 2
_STREAM_BACKGROUND = 16  # + k for background k

#: Poisson-mode event lists are padded to a multiple of this, so that shapes repeat.
PAD_MULTIPLE = 256
# Tail probability per realisation allowed for "more signal events than sized for" and for
# "fewer accepted candidates than needed" (each ~1e-9; a shortfall is redrawn, never biased).
_TAIL = 1e-9
_TAIL_Z = 6.0  # one-sided normal quantile of _TAIL
_MAX_ATTEMPTS = 8
# Elements (slots + draws) per vmapped chunk of realisations under lax.map (accelerators).
_CHUNK_ELEMENTS = 1 << 24

# Incremented each time the batched kernel is traced (tests check that repeated calls with the
# same shapes reuse the compiled code).
_TRACE_COUNT = 0


# ----------------------------------------------------------------------------------------------
# the jnp kernel


def _delay_extremes(model: SourceModel, lam: jax.Array, kappa: jax.Array,
                    order: int) -> tuple[jax.Array, jax.Array]:
    d_lo = delay(model.e_min, lam, kappa, order, model.e_ref)
    d_hi = delay(model.e_max, lam, kappa, order, model.e_ref)
    return jnp.minimum(d_lo, d_hi), jnp.maximum(d_lo, d_hi)


def emission_window(model: SourceModel, lam: jax.Array, kappa: jax.Array,
                    order: int) -> tuple[jax.Array, jax.Array]:
    """Emission times that can be observed inside the window: [t_min − max Δt, t_max − min Δt].

    Δt(E) is monotonic in E for E > 0, so its extremes on [e_min, e_max] are at the ends.

    Returns
    -------
    lo, hi : array [s]
    """
    d_min, d_max = _delay_extremes(model, lam, kappa, order)
    return model.t_min - d_max, model.t_max - d_min


@functools.partial(jax.jit, static_argnames=("order", "num_nodes"))
def signal_acceptance(model: SourceModel, lam: jax.Array, kappa: jax.Array, order: int,
                      num_nodes: int = 128) -> jax.Array:
    """Probability that a signal candidate drawn on the emission window is observed inside.

    N_s(λ) / ∫_lo^hi C with N_s(λ) = ∫ Γ_s(E) [C_int(t_max − Δt) − C_int(t_min − Δt)] dE by
    Gauss–Legendre in log E (used to size the candidate draws; it need not be exact).
    """
    x, w = np.polynomial.legendre.leggauss(num_nodes)
    log_lo, log_hi = jnp.log(model.e_min), jnp.log(model.e_max)
    half = 0.5 * (log_hi - log_lo)
    energy = jnp.exp(log_lo + half * (1.0 + x))
    dt_s = delay(energy, lam, kappa, order, model.e_ref)
    inside = model.template.integral(model.t_min - dt_s, model.t_max - dt_s)
    n_s = jnp.sum(w * half * energy * model.spectrum.pdf(energy) * inside)
    lo, hi = emission_window(model, lam, kappa, order)
    return n_s / model.template.integral(lo, hi)


def _realization(key: jax.Array, count: jax.Array, attempt: jax.Array, model: SourceModel,
                 lam: jax.Array, kappa: jax.Array, order: int, num_slots: int,
                 num_candidates: int, background_sizes: tuple[int, ...]
                 ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """One realisation: (time, energy, component) of shape (num_slots,) and a flag.

    The flag says that the signal candidates and the background draws sufficed.
    """
    slots = jnp.arange(num_slots)
    mask = slots < count

    # class of every event: i.i.d. categorical with the card's fractions (0 signal, k bkg k)
    if model.background_spectra:
        fractions = jnp.concatenate([model.signal_fraction[None],
                                     jnp.asarray(model.background_fractions).reshape(-1)])
        label = choose(jax.random.fold_in(key, _STREAM_LABEL), fractions,
                        (num_slots,)).astype(jnp.int32)
    else:  # signal only: no draw needed
        label = jnp.zeros((num_slots,), jnp.int32)
    label = jnp.where(mask, label, -1)

    # signal: candidates on the emission window, kept when observed inside the window
    k_signal = jax.random.fold_in(jax.random.fold_in(key, _STREAM_SIGNAL), attempt)
    k_time, k_energy = jax.random.split(k_signal)
    lo, hi = emission_window(model, lam, kappa, order)
    t_emit = model.template.sample(k_time, (num_candidates,), lo, hi)
    e_cand = model.spectrum.sample(k_energy, (num_candidates,))
    t_obs = t_emit + delay(e_cand, lam, kappa, order, model.e_ref)
    accepted = (t_obs >= model.t_min) & (t_obs <= model.t_max)
    # stable compaction: the j-th accepted candidate goes to position j (O(M) scatter), and
    # the j-th signal event takes it
    position = jnp.cumsum(accepted) - 1
    dest = jnp.where(accepted & (position < num_slots), position, num_slots)
    sig_time = jnp.full((num_slots,), model.t_max).at[dest].set(t_obs, mode="drop")
    sig_energy = jnp.full((num_slots,), model.e_min).at[dest].set(e_cand, mode="drop")
    is_signal = label == 0
    rank = jnp.clip(jnp.cumsum(is_signal) - 1, 0, num_slots - 1)
    time = jnp.where(is_signal, sig_time[rank], model.t_max)
    energy = jnp.where(is_signal, sig_energy[rank], model.e_min)
    enough = jnp.sum(accepted) >= jnp.sum(is_signal)

    # backgrounds: flat in time, own spectra; draw only as many as the class can need
    duration = model.t_max - model.t_min
    for k, (spec, size) in enumerate(zip(model.background_spectra, background_sizes,
                                         strict=True)):
        k_bg = jax.random.fold_in(jax.random.fold_in(key, _STREAM_BACKGROUND + k), attempt)
        k_t, k_e = jax.random.split(k_bg)
        t_k = model.t_min + jax.random.uniform(k_t, (size,), dtype=jnp.float64) * duration
        e_k = spec.sample(k_e, (size,))
        in_class = label == k + 1
        rank = jnp.clip(jnp.cumsum(in_class) - 1, 0, size - 1)
        time = jnp.where(in_class, t_k[rank], time)
        energy = jnp.where(in_class, e_k[rank], energy)
        enough = enough & (jnp.sum(in_class) <= size)

    component = label
    # No time sort here: the likelihood does not need an order, and a sort would cost about a
    # third of the run time; event_list() and to_event_list() sort by time.
    return time, energy, component, enough


@functools.partial(jax.jit, static_argnames=("order", "num_slots", "num_candidates",
                                             "background_sizes", "batch_size"))
def _simulate_batch(keys: jax.Array, counts: jax.Array, attempt: jax.Array, model: SourceModel,
                    lam: jax.Array, kappa: jax.Array, *, order: int, num_slots: int,
                    num_candidates: int, background_sizes: tuple[int, ...],
                    batch_size: int | None):
    global _TRACE_COUNT
    _TRACE_COUNT += 1

    def one(args):
        key, count = args
        return _realization(key, count, attempt, model, lam, kappa, order, num_slots,
                            num_candidates, background_sizes)

    return jax.lax.map(one, (keys, counts), batch_size=batch_size)


@jax.jit
def _realization_keys(key: jax.Array, index: jax.Array) -> jax.Array:
    return jax.vmap(jax.random.fold_in, (None, 0))(key, index)


def _poisson_counts(key: jax.Array, mean: float, num_realizations: int) -> np.ndarray:
    """Poisson(mean) event counts of the realisations (R,), drawn on the host.

    numpy's exact Poisson sampler, seeded from the key's count stream: deterministic in the
    key, count i independent of R (a prefix of one stream), and no XLA compilation per R
    (jax.random.poisson took ~2 s to compile for each new R).
    """
    words = np.asarray(jax.random.key_data(jax.random.fold_in(key, _STREAM_COUNT)))
    rng = np.random.default_rng([int(w) for w in words.reshape(-1)])
    return rng.poisson(mean, size=num_realizations).astype(np.int32)


# ----------------------------------------------------------------------------------------------
# sizing (host side, Python ints)


def _bucket(n: int) -> int:
    """Round up to a granularity of 1/16 of the leading power of two (shapes repeat)."""
    n = max(int(n), 1)
    step = 1 << max(0, n.bit_length() - 5)
    return -(-n // step) * step


def _class_bound(num_events: int, fraction: float) -> int:
    """A count that Binomial(num_events, fraction) exceeds with probability ≲ 1e-9."""
    if fraction >= 1.0:
        return int(num_events)
    return int(stats.binom.ppf(1.0 - _TAIL, num_events, fraction))


def _num_candidates(num_signal_max: int, acceptance: float) -> int:
    """Candidates M such that P(Binomial(M, p) < n) ≲ 1e-9 (normal approximation, z = 6)."""
    n = max(int(num_signal_max), 1)
    p = min(max(float(acceptance), 1e-12), 1.0)
    spread = _TAIL_Z * math.sqrt(p * (1.0 - p))
    root = (spread + math.sqrt(spread * spread + 4.0 * p * n)) / (2.0 * p)
    # +1 % and +16: rounding of boundary draws and the normal approximation's skew
    return _bucket(math.ceil(1.01 * root * root) + 16)


def _batch_size(num_realizations: int, elements_per_realization: int) -> int | None:
    """Realisations per vmapped chunk of ``lax.map``; None: one at a time (a scan).

    On CPU one realisation already holds thousands of elements, and a plain scan compiled
    about twice as fast and ran ~20 % faster than vmapped chunks (measured on the 2-core
    benchmark machine, benchmarks/README.md). Accelerators get vmapped chunks of about
    2^24 elements. Threefry keys make both give the same numbers.
    """
    if jax.default_backend() == "cpu":
        return None
    return max(1, min(num_realizations, _CHUNK_ELEMENTS // max(elements_per_realization, 1)))


# ----------------------------------------------------------------------------------------------
# result


@dataclass(frozen=True, eq=False)
class SimulatedBatch:
    """Simulated realisations of one source: padded arrays (R, N) and what made them.

    Attributes
    ----------
    time : ndarray (R, N) [s]
        Observed arrival times, in draw order (not sorted; classes i.i.d.), padding last.
    energy : ndarray (R, N) [TeV]
    mask : ndarray (R, N) bool
        True for real events (all True in ``"fixed"`` mode).
    component : ndarray (R, N) int32
        0 signal, k >= 1 background k of the card (``component_names[k]``), −1 padding.
    source, instrument, model : str
        Card names (model ``"none"`` when simulated without a dispersion card).
    lam : float [s TeV^-I]
        The propagation lag λ (without the intrinsic lag).
    order : int
    kappa : float
        κ_*(z) of the source under the model.
    e_ref : float [TeV]
    boost : float
    mode : str
        ``"fixed"`` or ``"poisson"``.
    params : tuple of float
        Dispersion-card parameter values used for κ_*.
    component_names : tuple of str
        ``("signal", background names...)``.
    description : str
        How the batch was made (no seed: the same text for any seed).
    seed : int or None
        The integer seed, when one was given.
    intrinsic_lag : float [s TeV^-I]
        Source-intrinsic lag τ in the source frame (order ``order``; 0 for none): the events
        carry the delay λκ_*(I+1)/2 (E^I − E_ref^I) + (1+z) τ ((E(1+z))^I − (E_ref(1+z))^I).
    """

    time: np.ndarray
    energy: np.ndarray
    mask: np.ndarray
    component: np.ndarray
    source: str
    instrument: str
    model: str
    lam: float
    order: int
    kappa: float
    e_ref: float
    boost: float
    mode: str
    params: tuple[float, ...]
    component_names: tuple[str, ...]
    description: str
    seed: int | None = None
    intrinsic_lag: float = 0.0

    @property
    def num_realizations(self) -> int:
        """Number of realisations R (rows of the arrays)."""
        return int(self.time.shape[0])

    @property
    def num_slots(self) -> int:
        """Number of event slots per realisation (columns; ``mask`` marks the real events)."""
        return int(self.time.shape[1])

    @property
    def counts(self) -> np.ndarray:
        """Number of events of each realisation (R,)."""
        return self.mask.sum(axis=1)

    def _meta(self, extra: tuple[str, ...] = ()) -> Any:
        from bayeslag.events import EventMeta

        notes = (self.description,
                 "components: " + ", ".join(f"{i} = {n}"
                                            for i, n in enumerate(self.component_names)),
                 *extra)
        return EventMeta(source=self.source, instrument=self.instrument, origin="simulated",
                         notes=notes)

    def event_list(self, i: int) -> Any:
        """Realisation ``i`` as a :class:`bayeslag.events.EventList`.

        Real events only, sorted by time.
        """
        from bayeslag.events import EventList

        if not -self.num_realizations <= i < self.num_realizations:
            raise IndexError(f"realisation {i} out of range 0..{self.num_realizations - 1}")
        i = i % self.num_realizations
        keep = self.mask[i]
        time, energy = self.time[i][keep], self.energy[i][keep]
        order = np.argsort(time, kind="stable")
        return EventList(time=time[order], energy=energy[order],
                         meta=self._meta((f"realisation {i} of {self.num_realizations}",)))

    def to_event_list(self) -> Any:
        """All realisations as one :class:`bayeslag.events.EventList`.

        It has a ``realization`` column; real events only, realisation by realisation, each
        sorted by time.
        """
        from bayeslag.events import EventList

        rows = np.broadcast_to(np.arange(self.num_realizations)[:, None], self.mask.shape)
        time, energy = self.time[self.mask], self.energy[self.mask]
        realization = rows[self.mask].astype(np.int64)
        order = np.lexsort((time, realization))
        return EventList(time=time[order], energy=energy[order],
                         realization=realization[order],
                         meta=self._meta((f"{self.num_realizations} realisations",)))


# ----------------------------------------------------------------------------------------------
# public entry point


def _frozen(a: Any, dtype: Any) -> np.ndarray:
    out = np.asarray(a, dtype=dtype)
    out.flags.writeable = False
    return out


def _finite_number(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def simulate(rng_key: Any, source: SourceCard | str | Path,
             model: DispersionCard | str | Path | None, lam: float, *, boost: float = 1,
             num_realizations: int = 1, mode: str = "fixed", params: Any = None,
             cosmo: Cosmology = DEFAULT_COSMOLOGY,
             intrinsic_lag: float = 0.0) -> SimulatedBatch:
    """Simulate realisations of a source with an injected lag (paper sec. III.A).

    Parameters
    ----------
    rng_key : int or jax PRNG key
        Seed (an int) or key; the result is a deterministic function of it.
    source : SourceCard, name or path
    model : DispersionCard, name or path, or None
        Lag-redshift model giving κ_*(z) and the order I; ``None`` means no dispersion
        (then ``lam`` must be 0).
    lam : float [s TeV^-I]
        Lag parameter λ = 1/(H0 Λ^I); 0 for no lag (34.6 s/TeV is Λ = E_P for JP, H0 = 73).
    boost : float
        Multiplies the card's ``num_events`` (the paper's boosted simulations use 10).
    num_realizations : int
    mode : {"fixed", "poisson"}
        ``"fixed"``: exactly round(boost × num_events) events per realisation;
        ``"poisson"``: a Poisson number with that mean, padded to a multiple of 256.
    params : mapping or sequence, optional
        Parameters of the dispersion card (defaults if omitted).
    cosmo : Cosmology
    intrinsic_lag : float [s TeV^-I]
        Source-intrinsic lag τ in the source frame, of the model's order I (I = 1 with
        ``model=None``): adds Δt_int(E) = (1+z) τ ((E(1+z))^I − (E_ref(1+z))^I) to every
        signal photon (PHYSICS.md, "Source-intrinsic lags"). 0 (the default) gives exactly
        the events of a call without it; with ``model=None`` it is a pure intrinsic lag.

    Returns
    -------
    SimulatedBatch
    """
    require_x64()
    card = load_source(source)
    theta: tuple[float, ...] = ()
    disp: DispersionCard | None = None
    if model is None:
        if lam != 0:
            raise ValueError("a non-zero lag needs a dispersion model (model=None means none)")
        order, kappa, model_name = 1, 0.0, "none"
    else:
        disp = model if isinstance(model, DispersionCard) else cards.load(model)
        order, model_name = disp.order, disp.name
        theta = tuple(float(v) for v in disp.parameter_vector(params))
        check_H0(card, cosmo.H0)  # a pulsar's z_eff must be made for this H0
        kappa = float(kappa_star(jnp.float64(card.redshift), disp, params, cosmo))
    if mode not in ("fixed", "poisson"):
        raise ValueError(f"mode must be 'fixed' or 'poisson', got {mode!r}")
    if isinstance(num_realizations, bool) or not isinstance(num_realizations, int | np.integer) \
            or num_realizations < 1:
        raise ValueError(f"num_realizations must be a positive integer, got {num_realizations!r}")
    if not (isinstance(boost, int | float | np.number) and math.isfinite(boost) and boost > 0):
        raise ValueError(f"boost must be a positive number, got {boost!r}")
    if not math.isfinite(float(lam)):
        raise ValueError(f"lam must be finite, got {lam!r}")
    if isinstance(intrinsic_lag, bool | str) or not _finite_number(intrinsic_lag):
        raise ValueError(f"intrinsic_lag must be a finite number [s/TeV^I], got "
                         f"{intrinsic_lag!r}")
    tau = float(intrinsic_lag) + 0.0  # -0.0 → 0.0
    num_realizations = int(num_realizations)
    mean_events = boost * card.num_events
    if mean_events * num_realizations > MAX_BATCH_EVENTS:
        raise ValueError(f"{num_realizations} realisations of {mean_events:.4g} events "
                         f"({mean_events * num_realizations:.3g} in all) exceed the "
                         f"{MAX_BATCH_EVENTS:.3g} events one batch may hold (int32 indexing "
                         "in XLA); simulate fewer realisations or a smaller boost per call")
    num_events = max(1, round(mean_events))

    key, seed = as_key(rng_key), int_seed(rng_key)
    if key.shape != ():
        raise ValueError(f"rng_key must be one key or an int seed, got shape {key.shape}")
    keys = _realization_keys(key, jnp.arange(num_realizations))
    if mode == "fixed":
        counts = np.full(num_realizations, num_events, dtype=np.int32)
        num_slots = num_events
    else:
        counts = _poisson_counts(key, mean_events, num_realizations)
        num_slots = -(-max(int(counts.max()), 1) // PAD_MULTIPLE) * PAD_MULTIPLE
    max_count = int(counts.max())

    src = card.model()
    mu_int = 0.0
    if tau == 0.0:  # exactly the kernel inputs of a simulation without an intrinsic lag
        lam_j, kappa_j = jnp.float64(lam), jnp.float64(kappa)
        with_tau = ""
    else:
        # total μ = λκ_* + μ_int, passed as (λ + μ_int/κ_*, κ_*), or as (μ, 1) where κ_* = 0
        mu_int = float(intrinsic_mu(jnp.float64(tau), jnp.float64(card.redshift), order))
        lam_eff = float(lam) + mu_int / kappa if kappa != 0.0 else math.inf
        if math.isfinite(lam_eff):
            lam_j, kappa_j = jnp.float64(lam_eff), jnp.float64(kappa)
        else:
            lam_j, kappa_j = jnp.float64(float(lam) * kappa + mu_int), jnp.float64(1.0)
        with_tau = f" with intrinsic lag tau = {tau:g} s/TeV^{order}"
    acceptance = float(signal_acceptance(src, lam_j, kappa_j, order))
    if not (math.isfinite(acceptance) and acceptance > 0.0):
        raise ValueError(f"source {card.name}: no signal emission can be observed inside the "
                         f"window at lam = {lam}{with_tau} (acceptance {acceptance}); check the "
                         "template and the window")
    if acceptance < MIN_ACCEPTANCE:
        raise ValueError(f"source {card.name}: at lam = {lam:g}{with_tau} only a fraction "
                         f"{acceptance:.3g} of the signal emission arrives inside the window "
                         f"(at least {MIN_ACCEPTANCE:g} needed: events are drawn by rejection); "
                         "the lag moves nearly all the signal out of the window: use a smaller "
                         "lag or a wider window")
    w_s = card.signal_fraction
    num_candidates = _num_candidates(_class_bound(max_count, w_s), acceptance)
    if num_candidates * num_realizations > MAX_BATCH_EVENTS:
        raise ValueError(f"source {card.name}: {num_realizations} realisations need "
                         f"{num_candidates} candidate draws each ({acceptance:.3g} of the signal "
                         f"arrives inside the window), more than the {MAX_BATCH_EVENTS:.3g} one "
                         "batch may hold; simulate fewer realisations per call")
    bg_sizes = tuple(_bucket(_class_bound(max_count, f) + 16) for f in
                     (b[1] for b in card.backgrounds))

    def run(sub_keys, sub_counts, attempt, m, sizes):
        chunk = _batch_size(len(sub_counts), num_slots + m + sum(sizes))
        return _simulate_batch(sub_keys, jnp.asarray(sub_counts), jnp.int32(attempt), src,
                               lam_j, kappa_j, order=order, num_slots=num_slots,
                               num_candidates=m, background_sizes=sizes, batch_size=chunk)

    time, energy, component, enough = (np.asarray(a) for a in
                                       run(keys, counts, 0, num_candidates, bg_sizes))
    attempt, m, sizes = 0, num_candidates, bg_sizes
    while not enough.all():
        # rare (~1e-9 per realisation): redraw the short realisations with twice the draws;
        # their classes are unchanged (same key), so the result stays exact
        attempt += 1
        if attempt >= _MAX_ATTEMPTS:
            raise RuntimeError(f"simulation of {card.name}: too few accepted signal candidates "
                               f"after {attempt} attempts (acceptance {acceptance:.3g})")
        m, sizes = _bucket(2 * m), tuple(_bucket(2 * n) for n in sizes)
        short = np.flatnonzero(~enough)
        t2, e2, c2, ok2 = (np.asarray(a) for a in run(keys[short], counts[short], attempt, m,
                                                       sizes))
        time, energy, component = time.copy(), energy.copy(), component.copy()
        time[short], energy[short], component[short] = t2, e2, c2
        enough = enough.copy()
        enough[short] = ok2

    names = ("signal", *card.background_names)
    lag_text = (f"lag lam = {float(lam):g} s/TeV^{order} with model {model_name} "
                f"(I = {order}, kappa_* = {kappa:.6g}"
                + (f", params {dict(zip(disp.parameters, theta, strict=True))}"
                   if disp is not None and disp.parameters else "")
                + f", H0 = {cosmo.H0:g}, Om0 = {cosmo.Om0:g})")
    if tau != 0.0:
        lag_text += (f", intrinsic lag tau = {tau:g} s/TeV^{order} in the source frame "
                     f"(mu_int = {mu_int:.6g} s/TeV^{order}, total lam*kappa_* + mu_int = "
                     f"{float(lam) * kappa + mu_int:.6g} s/TeV^{order})")
    description = (f"bayeslag.simulate: {num_realizations} realisation(s) of source "
                   f"{card.name} ({card.instrument or 'no instrument'}, z = {card.redshift:g}), "
                   f"{lag_text}, boost {boost:g}, mode {mode} "
                   f"({'exactly' if mode == 'fixed' else 'Poisson mean'} {mean_events:g} "
                   f"events per realisation), window [{card.t_min:g}, {card.t_max:g}] s x "
                   f"[{card.e_min:g}, {card.e_max:g}] TeV, signal fraction {w_s:g}")
    return SimulatedBatch(
        time=_frozen(time, np.float64), energy=_frozen(energy, np.float64),
        mask=_frozen(component >= 0, bool), component=_frozen(component, np.int32),
        source=card.name, instrument=card.instrument, model=model_name, lam=float(lam),
        order=order, kappa=kappa, e_ref=card.e_ref, boost=float(boost), mode=mode,
        params=theta, component_names=names, description=description, seed=seed,
        intrinsic_lag=tau,
    )
