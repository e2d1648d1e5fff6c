"""Unbinned maximum-likelihood spectra of a photon list: power law or cut-off power law.

:func:`fit_spectrum` maximises ``Σ log[(1 − f) Γ_s(E_i) + f Γ_b(E_i)]`` over the index (and
the cutoff energy, fitted as log E_cut), with Γ_s the normalised
:class:`~bayeslag.sources.spectra.PowerLaw` or :class:`~bayeslag.sources.spectra.PowerLawCutoff`
on [e_min, e_max] and an optional fixed background spectrum Γ_b of fixed fraction f. The 1σ
uncertainties are the square roots of the diagonal of the inverse Hessian of −log L at the
maximum (``jax.hessian``); the cutoff's is propagated from log E_cut (δE = E δlog E).
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

from bayeslag.building.selection import BuildError
from bayeslag.sources.card import INDEX_RANGE
from bayeslag.sources.spectra import PowerLaw, PowerLawCutoff

__all__ = ["SPECTRUM_KINDS", "SpectralFit", "fit_spectrum"]

#: Spectral shapes :func:`fit_spectrum` fits (the card's ``[signal.spectrum] kind``).
SPECTRUM_KINDS = ("power_law", "power_law_cutoff")
# log E_cut is bounded to [log e_min, log(100 e_max)]: below e_min the window holds the
# exponential tail only (the card's sampler keeps too few proposals), above 100 e_max the
# cutoff is invisible in the window.
_ECUT_LOW, _ECUT_HIGH = 1.0, 100.0


class SpectralFit(NamedTuple):
    """The result of :func:`fit_spectrum` (plain Python floats).

    Attributes
    ----------
    kind : str
        ``'power_law'`` or ``'power_law_cutoff'``.
    index, index_err : float
        Photon index and its 1σ uncertainty (inverse Hessian; NaN if the Hessian is singular).
    e_cut, e_cut_err : float or None [TeV]
        Cutoff energy and its 1σ uncertainty (cut-off power law only).
    e_min, e_max : float [TeV]
    num_events : int
    log_likelihood : float
        Σ log p(E_i) at the maximum.
    background_fraction : float
        The fixed background fraction of the mixture (0: none).
    converged : bool
        The optimiser's success flag and a gradient norm below 1e-4 per event.
    at_bound : bool
        A parameter sits at its bound (its uncertainty is then not meaningful).
    """

    kind: str
    index: float
    index_err: float
    e_cut: float | None
    e_cut_err: float | None
    e_min: float
    e_max: float
    num_events: int
    log_likelihood: float
    background_fraction: float
    converged: bool
    at_bound: bool

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (NaN as None, for JSON and TOML)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in self._asdict().items()}


def _spectrum(kind: str, theta: jax.Array, e_min: float, e_max: float) -> Any:
    if kind == "power_law":
        return PowerLaw(theta[0], e_min, e_max)
    return PowerLawCutoff(theta[0], jnp.exp(theta[1]), e_min, e_max)


@functools.lru_cache(maxsize=32)
def _make_nll(kind: str, e_min: float, e_max: float):
    def nll(theta, energy, log_bkg, frac, weight):
        log_s = _spectrum(kind, theta, e_min, e_max).log_pdf(energy)
        mix = jnp.where(frac > 0, jnp.logaddexp(jnp.log1p(-frac) + log_s,
                                                 jnp.log(jnp.where(frac > 0, frac, 1.0))
                                                 + log_bkg), log_s)
        return -jnp.sum(weight * mix)

    value_and_grad = jax.jit(jax.value_and_grad(nll))
    hessian = jax.jit(jax.hessian(nll))
    return value_and_grad, hessian


def fit_spectrum(energy: Any, e_min: float, e_max: float, kind: str = "power_law", *,
                 background: Any = None, background_fraction: float = 0.0,
                 weights: Any = None) -> SpectralFit:
    """Unbinned maximum-likelihood fit of a spectrum to energies on [e_min, e_max].

    Parameters
    ----------
    energy : array_like [TeV]
        Photon energies, all inside [e_min, e_max].
    e_min, e_max : float [TeV]
        The energy band the spectrum is normalised on.
    kind : {'power_law', 'power_law_cutoff'}
    background : PowerLaw or PowerLawCutoff, optional
        A fixed background spectrum (normalised on the same band) mixed in with
        ``background_fraction``.
    background_fraction : float
        Fraction of background photons, in [0, 1).
    weights : array_like, optional
        Positive per-event weights (e.g. the OFF-event weights of a background estimate),
        rescaled to mean 1 so that the inverse Hessian keeps the scale of N events; the
        uncertainties are then approximate (exact for equal weights).

    Returns
    -------
    SpectralFit

    Raises
    ------
    BuildError
        An unknown kind, too few events (fewer than 2, or 3 for the cutoff), energies outside
        the band, a bad background fraction.
    """
    if kind not in SPECTRUM_KINDS:
        raise BuildError(f"spectrum: unknown kind {kind!r}; expected one of "
                         f"{', '.join(SPECTRUM_KINDS)}", field="spectrum")
    e = np.asarray(energy, dtype=np.float64)
    if not (0 < e_min < e_max):
        raise BuildError(f"spectrum band: expected 0 < e_min < e_max, got {e_min!r}, "
                         f"{e_max!r} TeV", field="fit_band")
    need = 2 if kind == "power_law" else 3
    if e.ndim != 1 or e.size < need:
        raise BuildError(f"spectrum {kind}: {e.size} events, at least {need} needed",
                         field="fit_band")
    if np.any(e < e_min) or np.any(e > e_max):
        raise BuildError(f"spectrum: energies outside the band [{e_min!r}, {e_max!r}] TeV "
                         f"(from {float(e.min())!r} to {float(e.max())!r})", field="fit_band")
    frac = float(background_fraction)
    if not 0.0 <= frac < 1.0:
        raise BuildError(f"background fraction must be in [0, 1), got {frac!r}",
                         field="background")
    if frac > 0 and background is None:
        raise BuildError("a background fraction > 0 needs a background spectrum",
                         field="background")
    log_bkg = (np.zeros_like(e) if background is None else
               np.asarray(background.log_pdf(jnp.asarray(e)), dtype=np.float64))
    value_and_grad, hessian = _make_nll(kind, float(e_min), float(e_max))
    if weights is None:
        w = np.ones_like(e)
    else:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != e.shape or not np.all(np.isfinite(w)) or not np.all(w > 0):
            raise BuildError(f"spectrum weights: expected {e.size} positive finite weights",
                             field="background")
        w = w / np.mean(w)
    args = (jnp.asarray(e), jnp.asarray(log_bkg), jnp.asarray(frac), jnp.asarray(w))

    # start: the unbounded (Pareto) index MLE 1 + N / Σ log(E / e_min), inside the bounds
    log_ratio = float(np.sum(w * np.log(e / e_min)))
    start_index = 1.0 + e.size / log_ratio if log_ratio > 0 else 2.0
    lo_i, hi_i = INDEX_RANGE
    start_index = min(max(start_index, lo_i + 0.5), hi_i - 0.5)
    if kind == "power_law":
        x0 = np.array([start_index])
        bounds = [(lo_i, hi_i)]
    else:
        x0 = np.array([start_index - 0.5, math.log(e_max)])
        bounds = [(lo_i, hi_i), (math.log(_ECUT_LOW * e_min), math.log(_ECUT_HIGH * e_max))]

    def fun(x):
        v, g = value_and_grad(jnp.asarray(x), *args)
        return float(v), np.asarray(g, dtype=np.float64)

    res = scipy.optimize.minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                                  options={"maxiter": 500, "ftol": 1e-14, "gtol": 1e-9})
    x = np.asarray(res.x, dtype=np.float64)
    value, grad = fun(x)
    span = [b[1] - b[0] for b in bounds]
    at_bound = any(min(abs(xi - b[0]), abs(xi - b[1])) < 1e-6 * s
                   for xi, b, s in zip(x, bounds, span, strict=True))
    converged = bool(res.success) and (at_bound or float(np.max(np.abs(grad))) < 1e-4 * e.size)
    h = np.asarray(hessian(jnp.asarray(x), *args), dtype=np.float64)
    try:
        cov = np.linalg.inv(h)
        errs = np.sqrt(np.where(np.diag(cov) > 0, np.diag(cov), np.nan))
    except np.linalg.LinAlgError:
        errs = np.full(x.shape, np.nan)
    e_cut = e_cut_err = None
    if kind == "power_law_cutoff":
        e_cut = float(math.exp(x[1]))
        e_cut_err = float(e_cut * errs[1])
    return SpectralFit(kind=kind, index=float(x[0]), index_err=float(errs[0]), e_cut=e_cut,
                       e_cut_err=e_cut_err, e_min=float(e_min), e_max=float(e_max),
                       num_events=int(e.size), log_likelihood=float(-value),
                       background_fraction=frac, converged=converged, at_bound=bool(at_bound))
