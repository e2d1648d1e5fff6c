"""A plain NumPy/SciPy implementation of bayeslag's likelihood and of the paper's limit search.

Written the way a careful analyst would write it without JAX (arXiv:2412.16048 sec. III.B,
shared/PHYSICS.md 'Likelihood'); it is the baseline of ``benchmarks/bench_likelihood.py`` and an
independent check of :mod:`bayeslag.likelihood` / :mod:`bayeslag.frequentist`. It reads the
numbers of the source cards (``bayeslag.sources.load_source``) and of the dispersion cards
(``bayeslag.cards.load``: order and B_m terms) but evaluates nothing of bayeslag: no JAX,
no ``bayeslag.likelihood`` / ``bayeslag.frequentist`` / ``bayeslag.physics`` code.

Per event (t_i, E_i) inside the window [t_min, t_max] × [E_min, E_max]::

    p(t, E | μ) = w_s Γ_s(E) C(t − μ ℓ(E)) / N_s(μ) + Σ_k w_k Γ_k(E) / (t_max − t_min)

with μ = λ κ_*(z) [s TeV^-I], the lever ℓ(E) = (I+1)/2 (E^I − E_ref^I) (so Δt = μ ℓ), Γ the
normalised spectra (closed form for a power law, ``scipy.integrate.quad`` for a cutoff power
law), C the emission-time template and

    N_s(μ) = ∫ Γ_s(E) [A(t_max − μ ℓ(E)) − A(t_min − μ ℓ(E))] dE,   A(t) = ∫_{-∞}^t C,

where the time integral is the template's exact closed form (``scipy.special.ndtr`` for the
Gaussian pulses, with the upper tail Q(z) = Φ(−z) subtracted instead when both bounds lie
above the centre, so that a pulse pushed out of the window keeps full relative precision;
powers for the power-law decay) and the energy integral is **adaptive
``scipy.integrate.quad``** in v = log E (epsrel 1e-11, epsabs 0) with ``points=`` at the
energies where a template feature (pulse centre and centre ± 3σ on each side, the start of a
power-law decay) crosses t_min or t_max — the places where the integrand bends sharply. The
spectrum, the lever and the background density of each event are computed once per data set
(they do not depend on λ); the per-event sum is vectorised NumPy; λ values, realisations,
sources and cards are Python loops.

L_S = −2 Σ log p. The limit search of the paper, per card: a coarse scan on the same grid
bayeslag uses (65 points, sinh-spaced, ±4 × the lag that moves the highest-energy photons by
one window length, in μ for one source and in λ for a combination), then
``scipy.optimize.minimize_scalar(method='bounded')`` (Brent) between the neighbours of the best
grid point for λ_min, and ``scipy.optimize.brentq`` for the two crossings of L_min + 3.84,
bracketed by the first grid points above the target on each side (no crossing inside the
range: unbounded, NaN). Sources combine by summing L_S(λ κ_S).

κ_*(z) comes from the dispersion card's terms by nested ``scipy.integrate.quad``
(κ_* = ∫_0^z Σ_k c_k (1+z')^{a_k} HI(z')^{q_k} / E(z') dz', HI = E ∫_0^z dz'/E, flat ΛCDM,
H0 = 73, Ωm = 0.315).

``python benchmarks/numpy_reference.py`` checks the limits against
``bayeslag.frequentist.lag_limits`` on one simulation of each source (and their combination).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import integrate, optimize, special

_T_IMPORT = time.perf_counter()
from bayeslag.cards import load as load_card  # noqa: E402  (timed: it imports JAX)
from bayeslag.sources import (  # noqa: E402
    AsymmetricGaussianPulses,
    GaussianPulses,
    PowerLaw,
    PowerLawCutoff,
    PowerLawDecay,
    load_source,
)

#: Seconds this process spent importing bayeslag's cards and sources (which import JAX, a
#: cost a plain NumPy/SciPy analysis would not pay; bench_cli.py reports it separately).
BAYESLAG_IMPORT_S = time.perf_counter() - _T_IMPORT

DELTA_95 = 3.84
GRID_POINTS = 65
GRID_SPAN = 4.0
GRID_CONCENTRATION = 6.0
QUAD_EPSREL = 1e-11
SQRT_2PI = math.sqrt(2.0 * math.pi)
H0_DEFAULT, OM0_DEFAULT = 73.0, 0.315


# ----------------------------------------------------------------------------------------------
# κ_*(z) by quadrature


def kappa_star(z: float, model: str, Om0: float = OM0_DEFAULT) -> float:
    """κ_*(z) of a dispersion card by nested adaptive quadrature (flat ΛCDM)."""
    card = load_card(model)
    coeff = card.term_coefficients()
    ode = 1.0 - Om0

    def efunc(x):
        return math.sqrt(Om0 * (1.0 + x) ** 3 + ode)

    def hi(x):
        return efunc(x) * integrate.quad(lambda y: 1.0 / efunc(y), 0.0, x, epsabs=0,
                                         epsrel=1e-13)[0]

    def integrand(x):
        total = 0.0
        h = hi(x) if any(t.q for t in card.terms) else 1.0
        for c, t in zip(coeff, card.terms, strict=True):
            total += c * (1.0 + x) ** t.power * h ** t.q
        return total / efunc(x)

    return float(integrate.quad(integrand, 0.0, z, epsabs=0, epsrel=1e-13)[0])


# ----------------------------------------------------------------------------------------------
# spectra and templates (NumPy)


def _power_law_norm(index: float, lo: float, hi: float) -> float:
    if index == 1.0:
        return math.log(hi / lo)
    b = 1.0 - index
    return (hi ** b - lo ** b) / b


class Spectrum:
    """Normalised spectrum on [e_min, e_max]: pdf and log pdf (vectorised)."""

    def __init__(self, spec, e_min: float, e_max: float):
        self.index = float(spec.index)
        if isinstance(spec, PowerLaw):
            self.e_cut = math.inf
            self.log_norm = math.log(_power_law_norm(self.index, e_min, e_max))
        elif isinstance(spec, PowerLawCutoff):
            self.e_cut = float(spec.e_cut)
            norm = integrate.quad(lambda v: math.exp((1 - self.index) * v
                                                     - math.exp(v) / self.e_cut),
                                  math.log(e_min), math.log(e_max), epsabs=0, epsrel=1e-13)[0]
            self.log_norm = math.log(norm)
        else:
            raise TypeError(f"unsupported spectrum {type(spec).__name__}")

    def log_pdf(self, e):
        return -self.index * np.log(e) - e / self.e_cut - self.log_norm

    def pdf(self, e):
        return np.exp(self.log_pdf(e))


class Template:
    """Emission-time template C(t): density, log density, ∫_a^b C and feature times."""

    def __init__(self, tpl):
        self.kind = type(tpl).__name__
        if isinstance(tpl, GaussianPulses):
            self.centre = np.asarray(tpl.means, float)
            self.s_rise = self.s_decay = np.asarray(tpl.sigmas, float)
            self.amp = np.asarray(tpl.amplitudes, float)
        elif isinstance(tpl, AsymmetricGaussianPulses):
            self.centre = np.asarray(tpl.peaks, float)
            self.s_rise = np.asarray(tpl.sigma_rise, float)
            self.s_decay = np.asarray(tpl.sigma_decay, float)
            self.amp = np.asarray(tpl.amplitudes, float)
        elif isinstance(tpl, PowerLawDecay):
            self.index = float(tpl.index)
            self.t_start = float(tpl.t_start)
        else:
            raise TypeError(f"unsupported template {type(tpl).__name__}")
        self.pulses = self.kind != "PowerLawDecay"
        self.symmetric = self.kind == "GaussianPulses"

    # -- densities, vectorised over events (one NumPy pass per pulse) --
    def density(self, t):
        if not self.pulses:
            on = t >= self.t_start
            return np.where(on, np.exp(-self.index * np.log(np.where(on, t, 1.0))), 0.0)
        total = np.zeros_like(t)
        for c, sr, sd, a in zip(self.centre, self.s_rise, self.s_decay, self.amp, strict=True):
            d = t - c
            z = d / sr if self.symmetric else d / np.where(d < 0, sr, sd)
            total += a * np.exp(-0.5 * z * z)
        return total

    def log_density(self, t):
        if not self.pulses:
            on = t >= self.t_start
            return np.where(on, -self.index * np.log(np.where(on, t, 1.0)), -np.inf)
        terms = []
        for c, sr, sd, a in zip(self.centre, self.s_rise, self.s_decay, self.amp, strict=True):
            d = t - c
            z = d / sr if self.symmetric else d / np.where(d < 0, sr, sd)
            terms.append(math.log(a) - 0.5 * z * z)
        return special.logsumexp(np.stack(terms), axis=0)

    # -- exact time integral ∫_a^b C (scalar or array bounds, a <= b) --
    def integral(self, a, b):
        if not self.pulses:
            s, k = self.t_start, self.index
            a, b = np.maximum(a, s), np.maximum(b, s)
            if k == 1.0:
                return np.log(b / a)
            return (b ** (1.0 - k) - a ** (1.0 - k)) / (1.0 - k)
        a = np.asarray(a, float)[..., None]
        b = np.asarray(b, float)[..., None]
        if self.symmetric:
            total = self.amp * self.s_rise * SQRT_2PI * _phi_diff((a - self.centre) / self.s_rise,
                                                                  (b - self.centre) / self.s_rise)
        else:  # rising half on (−∞, peak], decaying half on [peak, ∞)
            da, db = a - self.centre, b - self.centre
            rise = _phi_diff(np.minimum(da, 0.0) / self.s_rise, np.minimum(db, 0.0) / self.s_rise)
            decay = _phi_diff(np.maximum(da, 0.0) / self.s_decay,
                              np.maximum(db, 0.0) / self.s_decay)
            total = self.amp * SQRT_2PI * (self.s_rise * rise + self.s_decay * decay)
        return np.sum(total, axis=-1)

    def features(self) -> np.ndarray:
        """Times [s] where ∫ C over a window bends sharply as the window slides."""
        if not self.pulses:
            return np.asarray([self.t_start])
        k = np.asarray([-3.0, 0.0, 3.0])
        sig = np.where(k < 0, self.s_rise[:, None], self.s_decay[:, None])
        return (self.centre[:, None] + sig * k).ravel()


def _phi_diff(z_lo, z_hi):
    """Φ(z_hi) − Φ(z_lo), using Q = Φ(−z) when both bounds are in the upper tail."""
    upper = z_lo > 0.0
    return np.where(upper, special.ndtr(-z_lo) - special.ndtr(-z_hi),
                    special.ndtr(z_hi) - special.ndtr(z_lo))


# ----------------------------------------------------------------------------------------------
# the likelihood of one source


class SourceLikelihood:
    """L_S(μ) = −2 Σ log p(t_i, E_i | μ) of one data set of one source card.

    Parameters
    ----------
    source : card name, path or SourceCard
    time, energy : arrays of the events [s], [TeV] (inside the card's window)
    order : order I of the dispersion relation
    """

    def __init__(self, source, time, energy, order: int = 1):
        card = load_source(source)
        self.card = card
        self.name = card.name
        self.order = int(order)
        self.t_min, self.t_max = float(card.t_min), float(card.t_max)
        self.e_min, self.e_max = float(card.e_min), float(card.e_max)
        self.e_ref = float(card.e_ref)
        self.redshift = float(card.redshift)
        self.template = Template(card.template)
        self.spectrum = Spectrum(card.spectrum, self.e_min, self.e_max)
        self.w_s = 1.0 - sum(f for _, f, _ in card.backgrounds)
        self.time = np.asarray(time, float)
        self.energy = np.asarray(energy, float)
        inside = ((self.time >= self.t_min) & (self.time <= self.t_max)
                  & (self.energy >= self.e_min) & (self.energy <= self.e_max))
        if not inside.all():
            raise ValueError(f"{np.sum(~inside)} events outside the window of {self.name}")
        self.num_events = self.time.size
        self.factor = 0.5 * (self.order + 1)
        # λ-independent per-event factors
        self.lever = self.factor * (self.energy ** self.order - self.e_ref ** self.order)
        log_spec = self.spectrum.log_pdf(self.energy)
        self.has_background = bool(card.backgrounds)
        if self.has_background:
            bkg = np.zeros_like(self.energy)
            for _, frac, spec in card.backgrounds:
                bkg += frac * Spectrum(spec, self.e_min, self.e_max).pdf(self.energy)
            self.bkg = bkg / (self.t_max - self.t_min)
            self.spec = self.w_s * np.exp(log_spec)
        else:
            self.const = math.log(self.w_s) + log_spec
        self._features = self.template.features()
        self._spectrum_lo, self._spectrum_hi = math.log(self.e_min), math.log(self.e_max)
        self.evaluations = 0

    # -- N_s(μ) by adaptive quadrature in log E --
    def normalisation(self, mu: float) -> float:
        tpl, spec = self.template, self.spectrum
        t_min, t_max, factor, order = self.t_min, self.t_max, self.factor, self.order
        e_ref_i = self.e_ref ** order

        def integrand(v):
            e = math.exp(v)
            dt = mu * factor * (e ** order - e_ref_i)
            return math.exp(-spec.index * v - e / spec.e_cut - spec.log_norm) * e \
                * float(tpl.integral(t_min - dt, t_max - dt))

        lo, hi = self._spectrum_lo, self._spectrum_hi
        points = None
        if mu != 0.0:
            rhs = (np.concatenate([t_min - self._features, t_max - self._features])
                   / (mu * factor) + e_ref_i)
            rhs = rhs[rhs > 0]
            v = np.log(rhs) / order
            v = np.unique(v[(v > lo) & (v < hi)])
            points = v if v.size else None
        val, _ = integrate.quad(integrand, lo, hi, points=points, epsabs=0.0,
                                epsrel=QUAD_EPSREL, limit=400)
        return val

    def __call__(self, mu: float) -> float:
        """L_S(μ) = −2 Σ log p."""
        self.evaluations += 1
        mu = float(mu)
        norm = self.normalisation(mu)
        shifted = self.time - mu * self.lever
        if self.has_background:
            p = self.spec / norm * self.template.density(shifted) + self.bkg
            return float(-2.0 * np.sum(np.log(p)))
        logp = self.const + self.template.log_density(shifted) - math.log(norm)
        return float(-2.0 * np.sum(logp))

    def mu_range(self) -> float:
        """The lag μ [s TeV^-I] that moves the highest-energy photons by one window length."""
        lever = self.factor * (self.e_max ** self.order - self.e_ref ** self.order)
        return (self.t_max - self.t_min) / abs(lever)


# ----------------------------------------------------------------------------------------------
# the paper's limit search


def sinh_grid(half_width: float, num: int = GRID_POINTS,
              concentration: float = GRID_CONCENTRATION) -> np.ndarray:
    """Symmetric scan grid on [−w, w], dense near 0 (the grid bayeslag's lag_limits uses)."""
    u = np.linspace(-1.0, 1.0, num)
    return half_width * np.sinh(concentration * u) / np.sinh(concentration)


@dataclass
class Limits:
    """λ_min (or μ_min), L_min and the two crossings of L_min + 3.84 (NaN: unbounded)."""

    x_min: float
    f_min: float
    x_low: float
    x_high: float
    at_edge: bool
    evaluations: int = 0
    extra: dict = field(default_factory=dict)

    def scaled(self, kappa: float) -> Limits:
        """μ result → λ = μ/κ (the two limits swap where κ < 0)."""
        a, b = self.x_low / kappa, self.x_high / kappa
        if kappa < 0:
            a, b = b, a
        return Limits(self.x_min / kappa, self.f_min, a, b, self.at_edge, self.evaluations)


def profile_limits(f: Callable[[float], float], grid: np.ndarray,
                   delta: float = DELTA_95) -> Limits:
    """Coarse scan on ``grid``, bounded Brent for the minimum, brentq for the two crossings."""
    count = [0]

    def g(x):
        count[0] += 1
        return f(x)

    vals = np.array([g(x) for x in grid])
    vals = np.where(np.isfinite(vals), vals, np.inf)
    n = grid.size
    i = int(np.argmin(vals))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, n - 1)]
    res = optimize.minimize_scalar(g, bounds=(lo, hi), method="bounded",
                                   options={"xatol": 1e-12 * (hi - lo)})
    x_min, f_min = float(res.x), float(res.fun)
    if vals[i] < f_min:
        x_min, f_min = float(grid[i]), float(vals[i])
    target = f_min + delta

    def crossing(a, b):
        return optimize.brentq(lambda x: g(x) - target, a, b, xtol=1e-13 * abs(b - a),
                               rtol=1e-13)

    above = vals >= target
    right = np.flatnonzero(above & (np.arange(n) > i))
    x_high = math.nan
    if right.size:
        j = right[0]
        x_high = crossing(max(grid[j - 1], x_min), grid[j])
    left = np.flatnonzero(above & (np.arange(n) < i))
    x_low = math.nan
    if left.size:
        j = left[-1]
        x_low = crossing(grid[j], min(grid[j + 1], x_min))
    return Limits(x_min, f_min, x_low, x_high, i in (0, n - 1), count[0])


def source_limits_mu(like: SourceLikelihood, num_grid: int = GRID_POINTS,
                     span: float = GRID_SPAN) -> Limits:
    """Profile of one source in μ = λκ (model-independent)."""
    return profile_limits(like, sinh_grid(span * like.mu_range(), num_grid))


def source_limits(like: SourceLikelihood, kappa: float, num_grid: int = GRID_POINTS,
                  span: float = GRID_SPAN) -> Limits:
    """The analyst's per-card fit: L_S(λ κ) profiled in λ (its own scan in λ)."""
    grid = sinh_grid(span * like.mu_range() / abs(kappa), num_grid)
    return profile_limits(lambda lam: like(lam * kappa), grid)


def combined_limits(likes: Sequence[SourceLikelihood], kappas: Sequence[float],
                    num_grid: int = GRID_POINTS, span: float = GRID_SPAN) -> Limits:
    """L_comb(λ) = Σ_S L_S(λ κ_S) profiled in λ; the scan range is the tightest source's."""
    width = min(span * lk.mu_range() / abs(k) for lk, k in zip(likes, kappas, strict=True)
                if k != 0.0)

    def f(lam):
        return sum(lk(lam * k) for lk, k in zip(likes, kappas, strict=True))

    return profile_limits(f, sinh_grid(width, num_grid))


def card_limits(likes: Sequence[SourceLikelihood], models: Sequence[str],
                kappas: dict[str, dict[str, float]], *, mu_trick: bool = False,
                combine: bool = True) -> dict:
    """Every card's per-source and combined limits for one set of data sets.

    ``mu_trick=False``: the straightforward analysis, one λ fit per (card, source);
    ``mu_trick=True``: each source profiled once in μ and divided by κ for every card (the
    combined fits cannot share work this way and are done per card in both variants).
    """
    out: dict = {"per_source": {lk.name: {} for lk in likes}, "combined": {}}
    for lk in likes:
        if mu_trick:
            res_mu = source_limits_mu(lk)
            for m in models:
                out["per_source"][lk.name][m] = res_mu.scaled(kappas[m][lk.name])
        else:
            for m in models:
                out["per_source"][lk.name][m] = source_limits(lk, kappas[m][lk.name])
    if combine and len(likes) > 1:
        for m in models:
            out["combined"][m] = combined_limits(likes, [kappas[m][lk.name] for lk in likes])
    return out


# ----------------------------------------------------------------------------------------------
# self-check against bayeslag.frequentist.lag_limits


def rel_diff(a: float, b: float) -> float:
    """|a − b| / |b| (0 when both are NaN, inf when only one is)."""
    if math.isnan(a) and math.isnan(b):
        return 0.0
    if math.isnan(a) or math.isnan(b):
        return math.inf
    return abs(a - b) / abs(b) if b != 0 else abs(a - b)


def compare(ref: Limits, other: dict) -> dict:
    """Relative differences to a bayeslag result (dict with lambda_min, lambda_lim_low, ...).

    λ_min is compared relative to the width of the interval (it may be ≈ 0), the limits
    relative to themselves, L_min absolutely.
    """
    def num(x):
        return math.nan if x is None else float(x)

    low, high = num(other["lambda_lim_low"]), num(other["lambda_lim_high"])
    width = high - low if math.isfinite(high - low) else abs(num(other["lambda_min"])) or 1.0
    return {
        "lambda_min_over_width": abs(ref.x_min - num(other["lambda_min"])) / width,
        "lambda_lim_low": rel_diff(ref.x_low, low),
        "lambda_lim_high": rel_diff(ref.x_high, high),
        "neg2logL_min_abs": abs(ref.f_min - num(other["neg2logL_min"])),
    }


MODELS = ("JP", "SpaM", "RekaP", "CInd", "DSR1", "DSR2")


def _self_check(seed: int = 7, boost: float = 1.0) -> int:  # pragma: no cover - a script
    import time

    import jax.numpy as jnp

    from bayeslag import frequentist as fq
    from bayeslag import physics
    from bayeslag.likelihood import EventData
    from bayeslag.simulate import simulate
    from bayeslag.sources import available_sources

    names = available_sources()
    kappas = {m: {s: kappa_star(load_source(s).redshift, m) for s in names} for m in MODELS}
    worst_kappa = max(abs(kappas[m][s] / float(physics.kappa_star(load_source(s).redshift,
                                                                   load_card(m))) - 1)
                      for m in MODELS for s in names)
    print(f"κ_* by scipy quad vs bayeslag.physics: max relative difference {worst_kappa:.2e}")
    likes, datas = [], []
    for s in names:
        b = simulate(seed, s, "JP", 0.0, boost=boost)
        t, e = b.time[0][b.mask[0]], b.energy[0][b.mask[0]]
        likes.append(SourceLikelihood(s, t, e, order=1))
        datas.append((EventData(jnp.asarray(t), jnp.asarray(e), jnp.ones(t.size, bool)), s))
    worst_lim = worst_min = 0.0
    for m in MODELS:
        start = time.perf_counter()
        res = card_limits(likes, [m], kappas)
        took = time.perf_counter() - start
        rows = [(lk.name, res["per_source"][lk.name][m], fq.lag_limits([d], m).to_dict())
                for lk, d in zip(likes, datas, strict=True)]
        rows.append(("combined", res["combined"][m], fq.lag_limits(datas, m).to_dict()))
        for name, ref, other in rows:
            d = compare(ref, other)
            worst_lim = max(worst_lim, d["lambda_lim_low"], d["lambda_lim_high"])
            worst_min = max(worst_min, d["lambda_min_over_width"])
            print(f"{m:6s} {name:18s} λ_min {ref.x_min:11.4g} [{ref.x_low:11.5g}, "
                  f"{ref.x_high:11.5g}]  Δ: min/width {d['lambda_min_over_width']:.1e} low "
                  f"{d['lambda_lim_low']:.1e} high {d['lambda_lim_high']:.1e} "
                  f"L_min {d['neg2logL_min_abs']:.1e}")
        print(f"  ({took:.1f} s of NumPy for {m})")
    print(f"largest relative difference to lag_limits: limits {worst_lim:.2e}, λ_min "
          f"{worst_min:.2e} of the interval width (bounded Brent locates a minimum from function "
          "values only, to ~1e-6 of the width; the limits are roots and agree far better)")
    return 0 if worst_lim < 1e-8 and worst_min < 1e-5 else 1


def _file_run(path: str, source: str, models: Sequence[str], mu_trick: bool) -> int:
    """Six cards' limits on one event file, as a whole NumPy/SciPy analysis (bench_cli.py).

    Reads TIME [s] and ENERGY [TeV] of the EVENTS table with astropy, builds the likelihood,
    computes κ_* by quadrature and the limits per card (or μ once with ``mu_trick``), and
    prints one JSON object with the limits and the timings of each step [s].
    """  # pragma: no cover - a script
    import json

    start = time.perf_counter()
    from astropy.io import fits

    with fits.open(path) as hdul:
        table = hdul["EVENTS"].data
        t = np.asarray(table["TIME"], dtype=np.float64)
        e = np.asarray(table["ENERGY"], dtype=np.float64)
    read = time.perf_counter()
    like = SourceLikelihood(source, t, e, order=1)
    z = like.redshift
    kappas = {m: {like.name: kappa_star(z, m)} for m in models}
    res = card_limits([like], models, kappas, mu_trick=mu_trick, combine=False)
    done = time.perf_counter()
    out = {"bayeslag_import_s": BAYESLAG_IMPORT_S, "read_s": read - start,
           "compute_s": done - read, "num_events": int(t.size), "mu_trick": mu_trick,
           "limits": {m: [r.x_min, r.x_low, r.x_high]
                      for m, r in res["per_source"][like.name].items()}}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":  # pragma: no cover
    import argparse

    parser = argparse.ArgumentParser(description="check numpy_reference against lag_limits, "
                                     "or (--events) run the six-card analysis of one file")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--boost", type=float, default=1.0)
    parser.add_argument("--events", help="an event file (FITS): limits for --models")
    parser.add_argument("--source", help="the source card of --events")
    parser.add_argument("--models", default=",".join(MODELS))
    parser.add_argument("--mu-trick", action="store_true",
                        help="profile μ once and divide by κ (else one λ fit per card)")
    a = parser.parse_args()
    if a.events:
        raise SystemExit(_file_run(a.events, a.source, a.models.split(","), a.mu_trick))
    raise SystemExit(_self_check(a.seed, a.boost))
