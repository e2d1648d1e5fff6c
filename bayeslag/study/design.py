"""Planning observations: the expected discrimination between cards if a source were added.

Issue 17.2 (``bayeslag design``). For a set of sources already observed and a candidate
source (a source card at a given redshift with an expected number of events), and for every
ordered pair of λ-only dispersion cards (A, the true card, its lag λ injected; B, the
alternative), this module gives the expected Bayes factor ln B(A vs B) = ln Z_A − ln Z_B and
the paper's likelihood-ratio significance sign(Δ) √|Δ|, Δ = L_B(λ̂_B) − L_A(λ̂_A) (sec. IV.C;
positive: the true card fits better), with their spread over realisations, by three paths.

Asimov (:func:`asimov_discrimination`)
    The expected (Asimov) −2 ln L_S(μ) of each source, N_S g_S(μ) with
    g_S(μ) = −2 ∫∫ p(t, E | μ_S) ln p(t, E | μ) dt dE (:func:`expected_curve`, the
    quadrature of :func:`fisher_information`), on the study's two-stage μ grid
    (:func:`asimov_grids`), then the study's stage 2 as below: the expected numbers, with
    the likelihood's full shape (measured against simulations: README, *Planning
    observations*).

Simulated (:func:`simulated_discrimination`)
    Realisations of every source under card A (:func:`bayeslag.study.grid_chunk`: simulation
    and the exact L_S(μ) = −2 ln L_S on the study's μ grids), and every card's λ_min and ln Z
    from the study's stage 2 (:func:`bayeslag.study.analysis_chunk`: cubic Hermite
    interpolants, profile search, posterior quadrature). The same numbers as ``bayeslag
    reproduce`` computes for its fig. 4.

Fisher (:func:`fisher_discrimination`)
    For a λ-only card the likelihood of source S depends on λ only through μ = λ κ_*(z_S).
    Around the injected μ_S = λ κ_A(z_S) the expected −2 ln L_S(μ) is
    N_S i_S(μ_S) (μ − μ_S)² + const, i_S the per-event Fisher information
    (:func:`fisher_information`: E[(∂ ln p/∂μ)²] by Gauss–Legendre quadrature over the
    observation window in (t, E) of the likelihood's own density
    :func:`bayeslag.likelihood.log_density_mu`). Then L_X(λ) = a_X λ² − 2 b_X λ + c is a
    parabola for every card X (a_X = Σ F_S κ_X,S², b_X = Σ F_S κ_X,S μ_S, c = Σ F_S μ_S²,
    F_S = N_S i_S), so on the expected (Asimov) data Δ = c − b_B²/a_B and, with the uniform
    prior U(−w_X, w_X) of the study,

        ln Z_X = −(c − b_X²/a_X)/2 + ½ ln(2π/a_X) − ln(2 w_X)
                 + ln[Φ(√a_X (w_X − λ̂_X)) − Φ(−√a_X (w_X + λ̂_X))],   λ̂_X = b_X/a_X

    (:func:`gaussian_evidence`). The spread: realisations of the same Gaussian model, the
    per-source estimates μ̂_S ~ N(μ_S, 1/F_S) put in place of μ_S (``num_toys`` of them). In
    this linear-Gaussian limit E[Δ] equals the Asimov Δ exactly (both fits have one free
    parameter) and E[ln B] equals the Asimov ln B. The parabola overestimates Δ where it is
    large (the likelihood rises less than quadratically far from μ_S: photons leave the
    window); closed forms, so the redshift scan and the sampling use it.

A source whose template has a jump inside the window (a power-law decay starting inside it)
has no Fisher information in the regular sense; the Fisher path is meant for smooth templates
(Gaussian pulses), and :func:`fisher_information` reports the quadrature's convergence so that
a template it does not resolve is seen.

Priors: ``"default"`` is the study's (each card's :func:`bayeslag.numpyro_models.
default_lambda_prior` over the sources of the combination: equal in μ of the most constraining
source), a number one half-width [s TeV^-I] for all cards (then ln B also holds the Occam
factor 1/|κ_*|; README, *Model comparison*).
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from scipy.special import log_ndtr

from bayeslag._internal.config import require_x64
from bayeslag._internal.toml import CardError, read_toml
from bayeslag.cards import DispersionCard, load
from bayeslag.frequentist import lambda_grid, mu_range
from bayeslag.likelihood import log_density_mu
from bayeslag.physics import DEFAULT_COSMOLOGY, Z_MAX, Cosmology, kappa_star
from bayeslag.sources import REPLACEABLE_TABLES, SourceCard, load_source, load_with_tables
from bayeslag.study.analysis import analysis_chunk
from bayeslag.study.config import FINE_WINDOW, LAMBDA_GRID, LAMBDA_SPAN, MU_SPAN
from bayeslag.study.grids import grid_chunk

__all__ = [
    "QUANTILES",
    "Candidate",
    "DesignError",
    "FisherInfo",
    "analyse_grids",
    "asimov_discrimination",
    "asimov_grids",
    "card_kappas",
    "expected_curve",
    "fisher_discrimination",
    "fisher_information",
    "gaussian_evidence",
    "load_candidates",
    "ordered_pairs",
    "prior_half_widths",
    "redshift_sampling",
    "simulated_discrimination",
    "source_infos",
    "summarise",
]

#: Quantiles of the spread over realisations (the study's 16/50/84 % band).
QUANTILES = (0.16, 0.5, 0.84)


class DesignError(ValueError):
    """Bad input to a design computation (candidates file, cards, settings): names what."""


# ----------------------------------------------------------------------------------------------
# candidates


@dataclasses.dataclass(frozen=True)
class Candidate:
    """A candidate source: a source card at a redshift with an expected number of events.

    Attributes
    ----------
    name : str
    card : SourceCard
        The card with ``redshift`` and ``num_events`` replaced by the candidate's.
    base : str
        The card it was made from (built-in name or path), as given.
    """

    name: str
    card: SourceCard
    base: str


def _candidate(where: str, row: Mapping[str, Any], folder: Path) -> Candidate:
    known = {"name", "card", "redshift", "num_events", *REPLACEABLE_TABLES}
    extra = sorted(set(row) - known)
    if extra:
        raise DesignError(f"{where}: unknown key(s) {', '.join(extra)}; a candidate has "
                          "name, card, redshift, num_events and, replacing the card's, "
                          + ", ".join(REPLACEABLE_TABLES))
    for key in ("card", "redshift"):
        if key not in row or row[key] in ("", None):
            raise DesignError(f"{where}: missing {key!r}")
    base = str(row["card"])
    path = folder / base
    tables = {k: row[k] for k in REPLACEABLE_TABLES if k in row}
    try:
        ref = path if path.is_file() else base
        card = load_with_tables(ref, tables, where) if tables else load_source(ref)
    except KeyError as exc:
        raise DesignError(f"{where}: card {base!r}: {exc.args[0]} (or give a path relative "
                          f"to {folder})") from None
    except (OSError, ValueError) as exc:
        if isinstance(exc, CardError) and exc.path == where:  # it names the candidate
            raise DesignError(f"{exc} (the candidate's tables replacing card {base!r}'s)"
                              ) from None
        raise DesignError(f"{where}: card {base!r}: {exc}") from None
    try:
        z = float(row["redshift"])
    except (TypeError, ValueError):
        raise DesignError(f"{where}: redshift {row['redshift']!r} is not a number") from None
    if not (math.isfinite(z) and 0.0 < z <= Z_MAX):
        raise DesignError(f"{where}: redshift {row['redshift']!r} must be in (0, {Z_MAX:g}]")
    n_raw = row.get("num_events")
    if n_raw in (None, ""):
        n_raw = card.num_events
    try:
        n = int(str(n_raw))
    except ValueError:
        raise DesignError(f"{where}: num_events {n_raw!r} is not an integer") from None
    if n < 1:
        raise DesignError(f"{where}: num_events must be >= 1, got {n}")
    name = str(row.get("name") or f"{card.name}@z{z:g}")
    return Candidate(name, dataclasses.replace(card, redshift=z, num_events=n,
                                               name=name.replace(" ", "_")), base)


def load_candidates(path: str | Path) -> list[Candidate]:
    """Read a candidates file (TOML ``[[candidate]]`` tables, or CSV with a header).

    Each candidate names a source card (built-in name, or a path relative to the file) and
    gives its ``redshift`` and, optionally, ``num_events`` (default the card's) and ``name``.
    A TOML candidate may also give its own ``window``, ``signal`` (``template``,
    ``spectrum``), ``backgrounds`` or ``e_ref``, replacing the card's
    (:func:`bayeslag.sources.load_with_tables`): a candidate's template, spectrum and
    background stated in the file itself.

    Raises
    ------
    DesignError
        Naming the file, the row and the key.
    """
    path = Path(path)
    if not path.is_file():
        raise DesignError(f"candidates file not found: {path}")
    if path.suffix.lower() == ".csv":
        with path.open(newline="", encoding="utf-8") as f:
            rows = [(f"{path}: row {i + 2}", r) for i, r in enumerate(csv.DictReader(f))]
    elif path.suffix.lower() == ".toml":
        try:
            data = read_toml(path)
        except Exception as exc:  # a malformed TOML file: say which
            raise DesignError(f"{path}: not valid TOML: {exc}") from None
        extra = sorted(set(data) - {"candidate"})
        if extra:
            raise DesignError(f"{path}: unknown top-level key(s) {', '.join(extra)}; expected "
                              "[[candidate]] tables")
        raw = data.get("candidate", [])
        if not isinstance(raw, list) or not all(isinstance(r, dict) for r in raw):
            raise DesignError(f"{path}: 'candidate' must be an array of tables [[candidate]]")
        rows = [(f"{path}: candidate[{i}]", r) for i, r in enumerate(raw)]
    else:
        raise DesignError(f"{path}: a candidates file is .toml or .csv")
    if not rows:
        raise DesignError(f"{path}: no candidates")
    out = [_candidate(where, row, path.parent) for where, row in rows]
    names = [c.name for c in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise DesignError(f"{path}: duplicate candidate name(s) {', '.join(dup)}")
    return out


def ordered_pairs(models: Sequence[str]) -> list[tuple[str, str]]:
    """Every ordered pair (true, alternative) of distinct cards."""
    return [(a, b) for a in models for b in models if a != b]


def _cards(models: Sequence[str | DispersionCard]) -> list[DispersionCard]:
    out = [m if isinstance(m, DispersionCard) else load(m) for m in models]
    bad = [c.name for c in out if c.parameters]
    if bad:
        raise DesignError(f"cards with free coefficients {bad}: the design compares λ-only "
                          "cards (fix the coefficients in a card of their own)")
    orders = {c.order for c in out}
    if len(orders) > 1:
        raise DesignError(f"cards of different orders {sorted(orders)} share no λ")
    return out


def _kappas(cards: Sequence[DispersionCard], sources: Sequence[SourceCard],
            cosmo: Cosmology) -> np.ndarray:
    z = jnp.asarray([s.redshift for s in sources], dtype=jnp.float64)
    return np.asarray([np.asarray(kappa_star(z, c, None, cosmo)) for c in cards])


def card_kappas(models: Sequence[str | DispersionCard], sources: Sequence[SourceCard],
                cosmo: Cosmology = DEFAULT_COSMOLOGY) -> tuple[np.ndarray, int]:
    """κ_*(z_S) (M, S) of each λ-only card at each source, and the cards' order I."""
    cards = _cards(models)
    return _kappas(cards, sources, cosmo), cards[0].order


def prior_half_widths(cards: Sequence[DispersionCard], sources: Sequence[SourceCard],
                      prior: str | float, cosmo: Cosmology = DEFAULT_COSMOLOGY) -> np.ndarray:
    """Half-widths w_X [s TeV^-I] of the uniform λ prior of each card for these sources.

    ``"default"``: the study's prior (:func:`bayeslag.study.specs.prior_half_width`, the
    upper bound of :func:`bayeslag.numpyro_models.default_lambda_prior`); a number: that.
    """
    if prior != "default":
        w = float(prior)
        if not (math.isfinite(w) and w > 0):
            raise DesignError(f"prior half-width must be a positive number, got {prior!r}")
        return np.full(len(cards), w)
    from bayeslag.numpyro_models import default_lambda_prior

    return np.asarray([float(default_lambda_prior(c, list(sources), cosmo).params["high"])
                       for c in cards])


# ----------------------------------------------------------------------------------------------
# Fisher information of a source


@dataclasses.dataclass(frozen=True)
class FisherInfo:
    """Per-event Fisher information of a source in μ at the injected μ.

    Attributes
    ----------
    mu : (n,) [s TeV^-I]
    info : (n,) [(s TeV^-I)^-2]
        E[(∂ ln p / ∂μ)²] per event.
    mass : (n,)
        ∫∫ p dt dE by the same quadrature (1 up to its error).
    rel_change : (n,)
        |info(2× time nodes) − info| / info: the quadrature's convergence.
    """

    mu: np.ndarray
    info: np.ndarray
    mass: np.ndarray
    rel_change: np.ndarray


def _composite_rule(lo: Any, hi: Any, panels: int, x: np.ndarray, w: np.ndarray
                   ) -> tuple[Any, Any]:
    """Nodes and weights of a composite Gauss–Legendre rule on [lo, hi] (traced bounds).

    ``panels`` equal panels, each with the rule ``(x, w)`` on [−1, 1]; flat arrays.
    """
    edges = lo + (hi - lo) * jnp.linspace(0.0, 1.0, panels + 1)
    half = 0.5 * jnp.diff(edges)[:, None]
    pts = edges[:-1, None] + half * (1.0 + x)
    return pts.reshape(-1), (half * w).reshape(-1)


@cache
def _fisher_fn(order: int, time_panels: int, energy_panels: int, nodes: int):
    x, w = np.polynomial.legendre.leggauss(nodes)

    def composite(lo, hi, panels):
        return _composite_rule(lo, hi, panels, x, w)

    def one(model, mu):
        t, wt = composite(model.t_min, model.t_max, time_panels)
        v, wv = composite(jnp.log(model.e_min), jnp.log(model.e_max), energy_panels)
        e = jnp.exp(v)
        we = wv * e  # dE = E dv
        tt, ee = t[:, None], e[None, :]

        def logp(m):
            return log_density_mu(tt, ee, m, model, order)

        lp, score = jax.jvp(logp, (mu,), (jnp.ones_like(mu),))
        p = jnp.exp(lp)
        ok = p > 0
        weight = wt[:, None] * we[None, :]
        info = jnp.sum(jnp.where(ok, weight * p * jnp.where(ok, score, 0.0) ** 2, 0.0))
        mass = jnp.sum(weight * p)
        return info, mass

    return jax.jit(jax.vmap(one, in_axes=(None, 0)))


def fisher_information(card: SourceCard | str, mu: Any, order: int = 1, *,
                       time_panels: int = 256, energy_panels: int = 32,
                       nodes: int = 8, check: bool = True) -> FisherInfo:
    """Per-event Fisher information of a source in μ = λ κ_* [s TeV^-I], at each ``mu``.

    i(μ) = ∫∫_window p(t, E | μ) (∂ ln p(t, E | μ)/∂μ)² dt dE, with p the likelihood's
    density (paper eq. realistic_pdf, the window normalisation N_s(μ) included), by
    composite Gauss–Legendre quadrature: ``time_panels`` × ``nodes`` nodes uniform in t
    and ``energy_panels`` × ``nodes`` in ln E. The expected −2 ln L of N events near μ is
    N i(μ) (μ' − μ)² + const. With ``check`` it is computed again with twice the time
    panels: ``info`` is then that finer value and ``rel_change`` the difference (NaN
    without ``check``).

    Parameters
    ----------
    card : SourceCard or name
    mu : float or array [s TeV^-I]
    order : int
        The order I of the cards.
    """
    require_x64()
    card = load_source(card)
    model = card.model()
    mu_arr = np.atleast_1d(np.asarray(mu, dtype=np.float64))
    if not np.all(np.isfinite(mu_arr)):
        raise DesignError(f"fisher_information: mu must be finite, got {mu!r}")
    info, mass = (np.asarray(a) for a in _fisher_fn(order, time_panels, energy_panels, nodes)(
        model, jnp.asarray(mu_arr)))
    if not check:
        return FisherInfo(mu_arr, info, mass, np.full(mu_arr.shape, np.nan))
    fine, _ = (np.asarray(a) for a in _fisher_fn(order, 2 * time_panels, energy_panels,
                                                   nodes)(model, jnp.asarray(mu_arr)))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(fine - info) / np.abs(info)
    return FisherInfo(mu_arr, fine, mass, rel)


def source_infos(sources: Sequence[SourceCard], mu_true: np.ndarray, order: int,
                 check: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Per-event Fisher information of each source at each card's injected μ.

    ``mu_true`` is (M, S); returns the (M, S) informations and (S,) the largest
    ``rel_change`` of each source's quadrature (one :func:`fisher_information` per source).
    """
    mu_true = np.asarray(mu_true, dtype=np.float64)
    infos = np.empty_like(mu_true)
    rel = np.empty(mu_true.shape[1])
    for j, s in enumerate(sources):
        fi = fisher_information(s, mu_true[:, j], order, check=check)
        infos[:, j] = fi.info
        rel[j] = float(np.nanmax(fi.rel_change)) if check else math.nan
    return infos, rel


@cache
def _expected_fn(order: int, time_panels: int, energy_panels: int, nodes: int):
    x, w = np.polynomial.legendre.leggauss(nodes)

    def composite(lo, hi, panels):
        return _composite_rule(lo, hi, panels, x, w)

    def curve(model, mu_true, grid):
        t, wt = composite(model.t_min, model.t_max, time_panels)
        v, wv = composite(jnp.log(model.e_min), jnp.log(model.e_max), energy_panels)
        e = jnp.exp(v)
        tt, ee = t[:, None], e[None, :]
        weight = wt[:, None] * (wv * e)[None, :] * jnp.exp(
            log_density_mu(tt, ee, mu_true, model, order))

        def f(m):
            lp = log_density_mu(tt, ee, m, model, order)
            return -2.0 * jnp.sum(jnp.where(weight > 0, weight * lp, 0.0))

        return jax.lax.map(lambda m: jax.jvp(f, (m,), (jnp.ones_like(m),)), grid)

    return jax.jit(curve)


def expected_curve(card: SourceCard | str, mu_true: float, grid: Any, order: int = 1, *,
                   time_panels: int = 64, energy_panels: int = 16, nodes: int = 8
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Expected −2 ln L per event on a μ grid for data made at ``mu_true`` (Asimov curve).

    g(μ) = −2 ∫∫ p(t, E | μ_true) ln p(t, E | μ) dt dE, and dg/dμ (forward mode), by the
    quadrature of :func:`fisher_information`. N g(μ) is the expected −2 ln L of N events:
    its minimum is at μ_true, its curvature there 2 N i(μ_true), and unlike the Fisher
    parabola it keeps the shape of the likelihood far from μ_true (events moved out of the
    window, pulses passing each other).

    Returns
    -------
    (values, derivatives), each (n,) [per event; derivatives in (s TeV^-I)^-1]
    """
    require_x64()
    card = load_source(card)
    g = jnp.asarray(np.asarray(grid, dtype=np.float64))
    vals, ders = _expected_fn(order, time_panels, energy_panels, nodes)(
        card.model(), jnp.float64(mu_true), g)
    return np.asarray(vals), np.asarray(ders)


def asimov_grids(sources: Sequence[SourceCard], mu_true: Sequence[float], order: int,
                 keys: Sequence[str]) -> dict[str, dict[str, np.ndarray]]:
    """The expected (Asimov) L_S(μ) of each source on the study's two-stage μ grid.

    Coarse sinh grid ±4.05 × :func:`bayeslag.frequentist.mu_range` (33 points,
    concentration 6), then 33 uniform nodes where the curve is within
    :data:`~bayeslag.study.config.FINE_WINDOW` of its minimum
    (:func:`bayeslag.study.grids.two_stage_grid`); values × the source's ``num_events``.
    One row ("realisation") per source, for :func:`analyse_grids`.
    """
    from bayeslag._internal.jaxtools import sinh_grid
    from bayeslag.study.grids import two_stage_grid

    out = {}
    for s, mt, key in zip(sources, mu_true, keys, strict=True):
        n = float(s.num_events)
        coarse = np.asarray(sinh_grid(MU_SPAN * mu_range(s, order), 33, 6.0))

        def evaluate(nodes, s=s, mt=mt, n=n):
            v, d = expected_curve(s, mt, nodes, order)
            return n * v[None], n * d[None]

        v0, d0 = evaluate(coarse)
        grid, vals, ders = two_stage_grid(coarse, v0, d0, 33, FINE_WINDOW, evaluate)
        out[key] = {"grid": grid, "values": vals, "derivatives": ders}
    return out


def asimov_discrimination(observed: Sequence[SourceCard], candidates: Sequence[Candidate],
                          models: Sequence[str | DispersionCard], lam: float, *,
                          prior: str | float = "default", cosmo: Cosmology = DEFAULT_COSMOLOGY,
                          progress: Any = None
                          ) -> dict[str, dict[tuple[str, str], dict[str, float]]]:
    """Δ, significance and ln B of every ordered pair on the Asimov data set (curves).

    Under each true card, the expected L_S(μ) of every source (:func:`asimov_grids`; the
    observed sources' curves shared by the candidates), then every card's λ_min and ln Z by
    the study's stage 2 (:func:`analyse_grids`) for the observed sources alone and with each
    candidate: the non-quadratic counterpart of :func:`fisher_discrimination`'s ``asimov``
    numbers.

    Returns
    -------
    dict: group (``"observed"``, then each candidate's name) → {(A, B): {"delta",
    "significance", "log_bayes_factor"}}.
    """
    require_x64()
    cards = _cards(models)
    names = [c.name for c in cards]
    order = cards[0].order
    obs = list(observed)
    every = [*obs, *(c.card for c in candidates)]
    kappa = _kappas(cards, every, cosmo)
    keys = [f"obs{j}" for j in range(len(obs))] + [f"cand{j}" for j in range(len(candidates))]
    groups: dict[str, tuple[list[SourceCard], list[str]]] = {}
    if obs:
        groups["observed"] = (obs, keys[:len(obs)])
    for j, c in enumerate(candidates):
        groups[c.name] = ([*obs, c.card], [*keys[:len(obs)], keys[len(obs) + j]])
    out: dict[str, dict[tuple[str, str], dict[str, float]]] = {}
    for i, a in enumerate(names):
        grids = asimov_grids(every, lam * kappa[i], order, keys)
        if progress is not None:
            progress(f"{a}: Asimov curves")
        res = analyse_grids(grids, groups, cards, prior=prior, cosmo=cosmo)
        for g in groups:
            st = _pair_stats(res[f"{g}/neg2logL_min"][0], res[f"{g}/log_evidence"][0], names)
            for key, v in st.items():
                if key[0] == a:
                    out.setdefault(g, {})[key] = {k: float(x) for k, x in v.items()}
    return out


# ----------------------------------------------------------------------------------------------
# Gaussian-in-μ sources: closed forms


def _log_box(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """ln[Φ(hi) − Φ(lo)] for lo < hi, stable in both tails."""
    flip = lo > 0  # both in the upper tail: Φ(hi) − Φ(lo) = Φ(−lo) − Φ(−hi)
    a = np.where(flip, -hi, lo)
    b = np.where(flip, -lo, hi)
    lb, la = log_ndtr(b), log_ndtr(a)
    with np.errstate(divide="ignore"):
        return lb + np.log1p(-np.exp(la - lb))


def gaussian_evidence(fisher: np.ndarray, mu_hat: np.ndarray, kappa: np.ndarray,
                      half_width: np.ndarray) -> dict[str, np.ndarray]:
    """Minimum of −2 ln L and ln Z of each card when every source is Gaussian in μ.

    L_X(λ) = Σ_S F_S (λ κ_X,S − μ̂_S)², prior λ ~ U(−w_X, w_X) (constants common to all
    cards dropped: only differences between cards mean anything).

    Parameters
    ----------
    fisher : (..., S) F_S [(s TeV^-I)^-2]
    mu_hat : (..., S) the sources' estimates μ̂_S [s TeV^-I]
    kappa : (M, S) κ_* of each card at each source
    half_width : (M,) [s TeV^-I]

    Returns
    -------
    dict with ``neg2logL_min``, ``lambda_min`` and ``log_evidence``, each (..., M).
    """
    f = np.asarray(fisher, dtype=np.float64)[..., None, :]
    m = np.asarray(mu_hat, dtype=np.float64)[..., None, :]
    k = np.asarray(kappa, dtype=np.float64)
    w = np.asarray(half_width, dtype=np.float64)
    a = np.sum(f * k * k, axis=-1)
    b = np.sum(f * k * m, axis=-1)
    c = np.sum(f * m * m, axis=-1)
    flat = a <= 0  # κ = 0 at every source: L does not depend on λ
    a_s = np.where(flat, 1.0, a)
    lam = np.where(flat, 0.0, b / a_s)
    lmin = np.where(flat, c, np.maximum(c - b * b / a_s, 0.0))
    root = np.sqrt(a_s)
    log_z = (-0.5 * lmin + 0.5 * np.log(2 * np.pi / a_s) - np.log(2 * w)
             + _log_box(root * (-w - lam), root * (w - lam)))
    log_z = np.where(flat, -0.5 * c, log_z)
    return {"neg2logL_min": lmin, "lambda_min": lam, "log_evidence": log_z}


def _pair_stats(lmin: np.ndarray, log_z: np.ndarray, names: Sequence[str]
                ) -> dict[tuple[str, str], dict[str, np.ndarray]]:
    """Per ordered pair (A, B), per realisation: Δ, its significance and ln B(A vs B).

    ``lmin`` and ``log_z`` are (R, M) for data made with card A; the rows of A come from
    the caller (one call per true card).
    """
    out = {}
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            if i == j:
                continue
            delta = lmin[..., j] - lmin[..., i]
            out[(a, b)] = {"delta": delta, "significance": np.sign(delta) * np.sqrt(np.abs(delta)),
                           "log_bayes_factor": log_z[..., i] - log_z[..., j]}
    return out


def summarise(values: np.ndarray) -> dict[str, float]:
    """Mean, standard deviation and the 16/50/84 % quantiles of values over realisations."""
    v = np.asarray(values, dtype=np.float64).ravel()
    q = np.quantile(v, QUANTILES) if v.size else [math.nan] * 3
    return {"mean": float(np.mean(v)), "std": float(np.std(v, ddof=1)) if v.size > 1 else 0.0,
            "q16": float(q[0]), "median": float(q[1]), "q84": float(q[2]), "n": int(v.size)}


def fisher_discrimination(sources: Sequence[SourceCard], models: Sequence[str | DispersionCard],
                          lam: float, *, boosts: Sequence[float] | None = None,
                          prior: str | float = "default", num_toys: int = 2000,
                          seed: int = 0, cosmo: Cosmology = DEFAULT_COSMOLOGY,
                          infos: np.ndarray | None = None) -> dict[str, Any]:
    """Fisher (parabola) discrimination of every ordered pair of cards on these sources.

    Parameters
    ----------
    sources : the source cards combined (their ``redshift`` and ``num_events``)
    models : the cards (λ-only, one order)
    lam : injected λ [s TeV^-I] under the true card of each pair
    boosts : optional factor per source on ``num_events``
    prior : ``"default"`` or a half-width [s TeV^-I]
    num_toys : Gaussian realisations (μ̂_S ~ N(μ_S, 1/F_S)) for the spread
    seed : of those
    infos : optional (M, S) per-event Fisher information of each source at each card's
        injected μ (:func:`source_infos`)

    Returns
    -------
    dict: ``pairs`` {(A, B): {"asimov": {delta, significance, log_bayes_factor},
    "toys": {quantity: summary}}}, ``fisher`` {A: (S,) N_S i_S}, ``kappa`` (M, S),
    ``half_width`` (M,), ``models``.
    """
    require_x64()
    cards = _cards(models)
    names = [c.name for c in cards]
    order = cards[0].order
    sources = list(sources)
    boosts = np.ones(len(sources)) if boosts is None else np.asarray(boosts, dtype=np.float64)
    counts = boosts * np.asarray([s.num_events for s in sources], dtype=np.float64)
    kappa = _kappas(cards, sources, cosmo)
    w = prior_half_widths(cards, sources, prior, cosmo)
    rng = np.random.default_rng(seed)
    pairs: dict[tuple[str, str], dict[str, Any]] = {}
    fishers = {}
    if infos is None:
        infos = source_infos(sources, lam * kappa, order)[0]
    for i, a in enumerate(names):
        mu_true = lam * kappa[i]
        f = counts * np.asarray(infos[i], dtype=np.float64)
        fishers[a] = f
        asimov = gaussian_evidence(f, mu_true, kappa, w)
        toys_mu = mu_true + rng.standard_normal((num_toys, len(sources))) / np.sqrt(f)
        toys = gaussian_evidence(f, toys_mu, kappa, w)
        st_a = _pair_stats(asimov["neg2logL_min"], asimov["log_evidence"], names)
        st_t = _pair_stats(toys["neg2logL_min"], toys["log_evidence"], names)
        for b in names:
            if b == a:
                continue
            pairs[(a, b)] = {"asimov": {k: float(v) for k, v in st_a[(a, b)].items()},
                             "toys": {k: summarise(v) for k, v in st_t[(a, b)].items()}}
    return {"pairs": pairs, "fisher": fishers, "kappa": kappa, "half_width": w,
            "models": names, "num_events": counts}


# ----------------------------------------------------------------------------------------------
# simulated path (the study's machinery)


def _grid_spec(card: SourceCard, model: str, lam: float, boost: float, realizations: int,
               seed: int, order: int, cosmo: Cosmology) -> dict[str, Any]:
    """A study grid chunk for one source (the study's grid settings, config.grid_spec)."""
    few = boost * card.num_events <= 1000
    boosted = boost > 1
    if boosted:
        coarse, conc, fine = (65, 6.0, 65) if few else (21, 8.0, 21)
    else:
        coarse, conc, fine = (513, 6.0, 0) if few else (65, 8.0, 0)
    return {"key": card.name, "source": card, "boost": float(boost), "model": model,
            "lam": float(lam), "seed": int(seed), "num_simulated": int(realizations),
            "num_kept": int(realizations), "grid_points": coarse + fine,
            "coarse_points": coarse, "fine_points": fine, "grid_concentration": conc,
            "fine_window": FINE_WINDOW, "order": order, "H0": cosmo.H0, "Om0": cosmo.Om0,
            "mode": "fixed"}


def _group(cards: Sequence[DispersionCard], members: Sequence[SourceCard], keys: Sequence[str],
           prior: str | float, cosmo: Cosmology) -> dict[str, Any]:
    kappa = _kappas(cards, members, cosmo)
    w = prior_half_widths(cards, members, prior, cosmo)
    order = cards[0].order
    for i, c in enumerate(cards):
        for s, k in zip(members, kappa[i], strict=True):
            g_half = MU_SPAN * mu_range(s, order)
            if w[i] * abs(k) > g_half:
                raise DesignError(f"the λ prior ±{w[i]:g} of {c.name} reaches μ = "
                                  f"{w[i] * abs(k):g} for {s.name}, beyond its likelihood grid "
                                  f"(±{g_half:g}); use a narrower prior")
    if len(members) == 1:
        lam_grid = np.zeros((len(cards), LAMBDA_GRID[0]))
    else:
        lam_grid = np.asarray([np.asarray(lambda_grid(list(members), list(kappa[i]), order,
                                                      num=LAMBDA_GRID[0], span=LAMBDA_SPAN,
                                                      concentration=LAMBDA_GRID[1]))
                               for i in range(len(cards))])
    return {"sources": list(keys), "kappa": kappa, "lam_grid": lam_grid, "half_width": w}


def analyse_grids(grids: Mapping[str, Mapping[str, np.ndarray]],
                  groups: Mapping[str, tuple[Sequence[SourceCard], Sequence[str]]],
                  models: Sequence[str | DispersionCard], *, prior: str | float = "default",
                  quadrature_points: int = 2049, cosmo: Cosmology = DEFAULT_COSMOLOGY
                  ) -> dict[str, np.ndarray]:
    """Every card's λ_min, min −2 ln L and ln Z per realisation from μ grids (study stage 2).

    Parameters
    ----------
    grids : key → {"grid" (n,), "values" (R, n), "derivatives" (R, n)}: L_S(μ) per source
    groups : name → (source cards, their keys in ``grids``)
    models : cards

    Returns
    -------
    dict ``"<group>/<quantity>"`` → (R, M), as :func:`bayeslag.study.analysis_chunk`.
    """
    cards = _cards(models)
    # one node count for every source, rounded up: the compiled stage 2 is reused by the
    # Asimov and the simulated grids of one group size
    points = -(-max(640, *(len(g["grid"]) for g in grids.values())) // 128) * 128
    spec = {"quadrature_points": int(quadrature_points),
            "grid_points": dict.fromkeys(grids, points),
            "groups": {name: _group(cards, members, keys, prior, cosmo)
                       for name, (members, keys) in groups.items()}}
    return analysis_chunk(spec, grids)


def simulated_discrimination(observed: Sequence[SourceCard], candidates: Sequence[Candidate],
                             models: Sequence[str | DispersionCard], lam: float, *,
                             observed_boost: float = 1.0, realizations: int = 100,
                             seed: int = 0, prior: str | float = "default",
                             cosmo: Cosmology = DEFAULT_COSMOLOGY, progress: Any = None
                             ) -> dict[str, dict[tuple[str, str], dict[str, np.ndarray]]]:
    """Simulated discrimination: the observed sources alone and with each candidate.

    For each true card A: ``realizations`` sets of every source simulated with λ under A
    (the observed sources' sets are shared by every candidate), L_S(μ) on the study's grids,
    then every card's results by the study's stage 2.

    Returns
    -------
    dict: group (``"observed"``, then each candidate's name) → {(A, B): {"delta",
    "significance", "log_bayes_factor"} arrays (R,)}.
    """
    require_x64()
    cards = _cards(models)
    names = [c.name for c in cards]
    order = cards[0].order
    if realizations < 2:
        raise DesignError(f"realizations must be >= 2, got {realizations}")
    obs = list(observed)
    out: dict[str, dict[tuple[str, str], dict[str, np.ndarray]]] = {}
    for i, a in enumerate(names):
        grids: dict[str, Any] = {}
        members = [(f"obs{j}", s, observed_boost) for j, s in enumerate(obs)]
        members += [(f"cand{j}", c.card, 1.0) for j, c in enumerate(candidates)]
        for k, (key, card, boost) in enumerate(members):
            s = int(np.random.SeedSequence([seed, i, k]).generate_state(1, np.uint64)[0] >> 2)
            spec = _grid_spec(card, a, lam, boost, realizations, s, order, cosmo)
            grids[key] = grid_chunk(spec)
            if progress is not None:
                progress(f"{a}: simulated {card.name}")
        obs_keys = [m[0] for m in members[:len(obs)]]
        groups: dict[str, tuple[list[SourceCard], list[str]]] = {}
        if obs:
            groups["observed"] = (obs, obs_keys)
        for j, c in enumerate(candidates):
            groups[c.name] = ([*obs, c.card], [*obs_keys, f"cand{j}"])
        res = analyse_grids(grids, groups, cards, prior=prior, cosmo=cosmo)
        for g in groups:
            st = _pair_stats(res[f"{g}/neg2logL_min"], res[f"{g}/log_evidence"], names)
            for key, v in st.items():
                if key[0] == a:
                    out.setdefault(g, {})[key] = v
    return out


# ----------------------------------------------------------------------------------------------
# redshift sampling (Fisher path)


def redshift_sampling(template: SourceCard, models: Sequence[str | DispersionCard],
                      lam: float, z_grid: Sequence[float], total_events: int,
                      num_sources: Sequence[int] = (1, 2, 3, 4), *,
                      cosmo: Cosmology = DEFAULT_COSMOLOGY,
                      infos: np.ndarray | None = None) -> dict[str, Any]:
    """The redshift sampling that maximises the minimum discrimination across pairs.

    K sources with the template's window, template and spectrum share ``total_events``
    equally; their redshifts are chosen (with repetition) from ``z_grid``. Each sampling's
    score is the smallest Asimov likelihood-ratio significance √Δ over every ordered pair of
    cards (Fisher path; prior-free). Every multiset of K redshifts is evaluated.

    Parameters
    ----------
    infos : optional (M, G) per-event Fisher information of the template at each card's
        injected μ = λ κ_A(z_g)

    Returns
    -------
    dict: per K the best sampling (redshifts, its score, the pair that limits it) and the
    score of the equal-events logarithmic spacing over ``z_grid``'s range; ``infos``.
    """
    cards = _cards(models)
    names = [c.name for c in cards]
    z_grid = np.asarray(z_grid, dtype=np.float64)
    kap = _kappas(cards, [dataclasses.replace(template, redshift=float(z)) for z in z_grid],
                  cosmo)  # (M, G)
    if infos is None:
        infos = np.asarray([fisher_information(template, lam * kap[i], cards[0].order,
                                               time_panels=512, check=False).info
                            for i in range(len(cards))])  # what check=True returns, once

    def score(idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Smallest significance over pairs (C,) and its pair (C,) of samplings idx (C, K)."""
        k = idx.shape[1]
        worst = np.full(idx.shape[0], np.inf)
        arg = np.zeros(idx.shape[0], dtype=np.int64)
        p = 0
        for i in range(len(cards)):
            f = (total_events / k) * infos[i][idx]  # (C, K)
            mu = lam * kap[i][idx]
            a_k = kap[:, idx]  # (M, C, K)
            a = np.sum(f * a_k * a_k, axis=-1)
            b = np.sum(f * a_k * mu, axis=-1)
            c = np.sum(f * mu * mu, axis=-1)
            with np.errstate(divide="ignore", invalid="ignore"):
                delta = np.where(a > 0, np.maximum(c - b * b / a, 0.0), c)
            for j in range(len(cards)):
                if j == i:
                    continue
                s = np.sqrt(delta[j])
                better = s < worst
                worst = np.where(better, s, worst)
                arg = np.where(better, p, arg)
                p += 1
        return worst, arg

    pairs = ordered_pairs(names)
    result: dict[str, Any] = {"z_grid": z_grid.tolist(), "total_events": int(total_events),
                              "lambda": float(lam), "by_num_sources": {}}
    for k in num_sources:
        combos = np.asarray(list(itertools.combinations_with_replacement(range(z_grid.size),
                                                                          int(k))))
        s, arg = score(combos)
        best = int(np.argmax(s))
        log_spaced = np.geomspace(z_grid[0], z_grid[-1], int(k)) if k > 1 else z_grid[-1:]
        near = np.asarray([[int(np.argmin(np.abs(np.log(z_grid / z)))) for z in log_spaced]])
        s_log, _ = score(near)
        result["by_num_sources"][str(k)] = {
            "best_redshifts": z_grid[combos[best]].tolist(),
            "best_min_significance": float(s[best]),
            "limiting_pair": list(pairs[int(arg[best])]),
            "log_spaced_redshifts": z_grid[near[0]].tolist(),
            "log_spaced_min_significance": float(s_log[0]),
            "samplings_evaluated": int(combos.shape[0]),
        }
    result["infos"] = np.asarray(infos)
    return result
