"""The time dependence of the instrument response: exposure segments A_j(E) and dispersions.

Time is cut into segments of at most ``segment_s`` seconds inside the good-time intervals; in
segment j the exposure is constant in time:

    A_j(E) × ℓ_j,     ℓ_j = live-time fraction (DEADC of the run),

and the energy dispersion is the run's own table D_j(E' | E) (one EDISP per DR1 run). Between
runs and outside GTIs the exposure is zero (no segment).

Zenith dependence (DL3 DR1: one AEFF table per run, at the run's mean zenith). The source's
zenith angle z(t) is computed with astropy (AltAz at the observatory: the header's GEOLAT /
GEOLON / ALTITUDE, else :data:`bayeslag.irf.dl3.HESS_SITE`) at each segment's mid time; each
run's table is assigned to that run's mean cos z over its GTIs (mean of cos z on a 10-s grid,
computed the same way). A_j(E) is then the linear interpolation in cos z between the run
tables sorted by their mean cos z (the nearest run's table outside the covered range). This
uses every run of the data set as a measurement of A_eff at its own zenith; it is exact at each
run's mean zenith and moves A_eff smoothly with z(t) through a run. ``zenith_interpolation=
False`` gives each segment its own run's table instead.

Everything here is plain numpy (built once per data set); the likelihood reads the arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import ndtr

__all__ = [
    "ExposureModel",
    "GaussianLogDispersion",
    "band_exposure",
    "exposure_from_functions",
    "exposure_from_runs",
    "log_gauss_legendre",
    "segment_edges",
    "source_zenith_deg",
]


class ExposureError(ValueError):
    """Bad exposure input (segments, GTIs, quadrature options)."""


def log_gauss_legendre(e_lo: float, e_hi: float, num_nodes: int = 288,
                       nodes_per_panel: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss–Legendre rule in log E on [e_lo, e_hi]: nodes [TeV] and weights [TeV].

    ``num_nodes`` must be a multiple of ``nodes_per_panel``; equal panels in log E.
    """
    if not 0 < e_lo < e_hi:
        raise ExposureError(f"true-energy range must satisfy 0 < e_lo < e_hi, got "
                            f"[{e_lo!r}, {e_hi!r}] TeV")
    if num_nodes < nodes_per_panel or num_nodes % nodes_per_panel:
        raise ExposureError(f"num_nodes={num_nodes} must be a positive multiple of "
                            f"nodes_per_panel={nodes_per_panel}")
    panels = num_nodes // nodes_per_panel
    x, w = np.polynomial.legendre.leggauss(nodes_per_panel)
    edges = np.linspace(np.log(e_lo), np.log(e_hi), panels + 1)
    half = 0.5 * np.diff(edges)[:, None]
    v = edges[:-1, None] + half * (1.0 + x)
    e = np.exp(v)
    return e.reshape(-1), (half * w * e).reshape(-1)


class GaussianLogDispersion:
    """D(E' | E): ln E' ~ Normal(ln E, σ²) (σ = ``sigma``, e.g. 0.1 for a 10 % resolution).

    ``pdf`` and ``response`` are closed forms; ``sample`` draws E' for given E.
    """

    def __init__(self, sigma: float) -> None:
        if not sigma > 0:
            raise ExposureError(f"dispersion sigma must be > 0, got {sigma!r}")
        self.sigma = float(sigma)

    def pdf(self, e_reco: Any, e_true: Any) -> np.ndarray:
        """D(E' | E) [TeV^-1]."""
        er = np.asarray(e_reco, np.float64)
        z = (np.log(er) - np.log(np.asarray(e_true, np.float64))) / self.sigma
        return np.exp(-0.5 * z * z) / (np.sqrt(2 * np.pi) * self.sigma * er)

    def response(self, e_lo: float, e_hi: float, e_true: Any) -> np.ndarray:
        """R(E) = P(e_lo ≤ E' ≤ e_hi | E)."""
        le = np.log(np.asarray(e_true, np.float64))
        return ndtr((np.log(e_hi) - le) / self.sigma) - ndtr((np.log(e_lo) - le) / self.sigma)

    def sample(self, rng: np.random.Generator, e_true: Any) -> np.ndarray:
        """Draws of E' [TeV] for the true energies ``e_true``."""
        e = np.asarray(e_true, np.float64)
        return e * np.exp(self.sigma * rng.standard_normal(e.shape))


@dataclass(frozen=True, eq=False)
class ExposureModel:
    """Piecewise-constant exposure on time segments, on true-energy quadrature nodes.

    Times are card times (file time − ``reference``) [s].

    Attributes
    ----------
    seg_lo, seg_hi : array (J,) [s]
    live : array (J,)
        Live-time fraction ℓ_j.
    aeff : array (J, K) [m²]
        A_j(E_k) (without the live fraction).
    nodes, weights : array (K,) [TeV]
        True-energy quadrature (composite Gauss–Legendre in log E).
    dispersion : array (J,) of int
        Index into ``dispersions`` per segment.
    dispersions : tuple
        Objects with ``pdf(e_reco, e_true)`` and ``response(e_lo, e_hi, e_true)``; empty for
        the δ dispersion (E' = E).
    run : array (J,) of int
        Run index per segment (−1 when not built from runs).
    zenith_deg : array (J,) or None
        Source zenith at the segment centre.
    reference : float [s]
        File time of card time 0.
    true_range : (float, float) [TeV] or None
        The interval the quadrature rule covers (Γ is normalised on it).
    """

    seg_lo: np.ndarray
    seg_hi: np.ndarray
    live: np.ndarray
    aeff: np.ndarray
    nodes: np.ndarray
    weights: np.ndarray
    dispersion: np.ndarray
    dispersions: tuple
    run: np.ndarray
    zenith_deg: np.ndarray | None = None
    reference: float = 0.0
    true_range: tuple[float, float] | None = None

    @property
    def edges(self) -> np.ndarray:
        """(J, 2) segment edges [s]."""
        return np.stack([self.seg_lo, self.seg_hi], axis=1)

    @property
    def values(self) -> np.ndarray:
        """(J, K) exposure A_j(E_k) × ℓ_j [m²]."""
        return self.aeff * self.live[:, None]

    def segment_of(self, time: Any) -> np.ndarray:
        """Segment index of each time (−1 outside every segment)."""
        t = np.asarray(time, np.float64)
        j = np.searchsorted(self.seg_lo, t, side="right") - 1
        jc = np.clip(j, 0, self.seg_lo.size - 1)
        ok = (j >= 0) & (t <= self.seg_hi[jc])
        return np.where(ok, jc, -1)

    def response(self, e_lo: float, e_hi: float) -> np.ndarray:
        """(J, K) R_j(E_k) = ∫_{e_lo}^{e_hi} D_j(E' | E_k) dE' (1 inside [e_lo, e_hi] for δ)."""
        if not self.dispersions:
            inside = (self.nodes >= e_lo) & (self.nodes <= e_hi)
            return np.broadcast_to(inside.astype(np.float64), self.aeff.shape).copy()
        per = np.stack([d.response(e_lo, e_hi, self.nodes) for d in self.dispersions])
        return per[self.dispersion]


def segment_edges(gti: np.ndarray, segment_s: float = 60.0) -> np.ndarray:
    """Cut good-time intervals (G, 2) into equal segments of at most ``segment_s`` (J, 2)."""
    if not segment_s > 0:
        raise ExposureError(f"segment_s must be > 0, got {segment_s!r}")
    out = []
    for a, b in np.asarray(gti, np.float64).reshape(-1, 2):
        if b <= a:
            continue
        n = max(1, int(np.ceil((b - a) / segment_s - 1e-9)))
        e = np.linspace(a, b, n + 1)
        out.append(np.stack([e[:-1], e[1:]], axis=1))
    if not out:
        raise ExposureError("no good-time interval of positive length")
    seg = np.concatenate(out)
    order = np.argsort(seg[:, 0])
    seg = seg[order]
    if np.any(seg[1:, 0] < seg[:-1, 1] - 1e-9):
        raise ExposureError("good-time intervals overlap")
    return seg


def source_zenith_deg(file_times: Any, ra: float, dec: float, mjdref: float, timesys: str,
                      site: tuple[float, float, float]) -> np.ndarray:
    """Zenith angle [deg] of (ra, dec) at file times [s since MJDREF] seen from ``site``.

    astropy AltAz (no refraction); IERS tables are the bundled ones (no download).
    """
    import astropy.units as u
    from astropy.coordinates import AltAz, EarthLocation, SkyCoord
    from astropy.time import Time
    from astropy.utils import iers

    t = np.asarray(file_times, np.float64)
    loc = EarthLocation.from_geodetic(site[1] * u.deg, site[0] * u.deg, site[2] * u.m)
    scale = timesys.lower() if timesys else "tt"
    with iers.conf.set_temp("auto_download", False), iers.conf.set_temp("auto_max_age", None):
        obstime = Time(mjdref, format="mjd", scale=scale) + t * u.s
        aa = SkyCoord(ra * u.deg, dec * u.deg).transform_to(AltAz(obstime=obstime,
                                                                  location=loc))
        return 90.0 - np.asarray(aa.alt.deg, np.float64)


def exposure_from_runs(runs: Any, nodes: np.ndarray, weights: np.ndarray, *,
                       reference: float, segment_s: float = 60.0,
                       zenith_interpolation: bool = True,
                       true_range: tuple[float, float] | None = None) -> ExposureModel:
    """The :class:`ExposureModel` of DL3 runs (:class:`bayeslag.irf.dl3.RunIRF`).

    Parameters
    ----------
    runs : sequence of RunIRF (sorted by TSTART)
    nodes, weights : true-energy quadrature [TeV]
    reference : float [s]
        File time of card time 0 (card t = file t − reference).
    segment_s : float [s]
        Longest segment.
    zenith_interpolation : bool
        Interpolate the run tables in cos z (module doc); False: each run's own table.
    true_range : (float, float) [TeV], optional
        The interval of the quadrature rule.
    """
    runs = tuple(runs)
    nodes = np.asarray(nodes, np.float64)
    tables = np.stack([r.effective_area(nodes) for r in runs])  # (R, K)
    segs, run_idx = [], []
    for i, r in enumerate(runs):
        s = segment_edges(r.gti, segment_s)
        segs.append(s)
        run_idx.append(np.full(s.shape[0], i))
    seg = np.concatenate(segs)
    run_idx = np.concatenate(run_idx)
    order = np.argsort(seg[:, 0])
    seg, run_idx = seg[order], run_idx[order]
    if np.any(seg[1:, 0] < seg[:-1, 1] - 1e-9):
        raise ExposureError("good-time intervals of different runs overlap")
    mid = 0.5 * (seg[:, 0] + seg[:, 1])
    zen = np.empty(mid.size)
    mean_cos = np.empty(len(runs))
    for i, r in enumerate(runs):
        sel = run_idx == i
        zen[sel] = source_zenith_deg(mid[sel], r.ra_obj, r.dec_obj, r.mjdref, r.timesys, r.site)
        grid = np.concatenate([np.arange(a, b, 10.0) for a, b in r.gti])
        z = source_zenith_deg(grid, r.ra_obj, r.dec_obj, r.mjdref, r.timesys, r.site)
        mean_cos[i] = float(np.mean(np.cos(np.radians(z))))
    if zenith_interpolation and len(runs) > 1:
        srt = np.argsort(mean_cos)
        cz = mean_cos[srt]
        cz_seg = np.cos(np.radians(zen))
        aeff = np.stack([np.interp(cz_seg, cz, tables[srt, k]) for k in range(nodes.size)],
                        axis=1)
    else:
        aeff = tables[run_idx]
    live = np.asarray([runs[i].deadc for i in run_idx], np.float64)
    return ExposureModel(seg_lo=seg[:, 0] - reference, seg_hi=seg[:, 1] - reference,
                         live=live, aeff=aeff, nodes=nodes,
                         weights=np.asarray(weights, np.float64), dispersion=run_idx.copy(),
                         dispersions=runs, run=run_idx, zenith_deg=zen,
                         reference=float(reference), true_range=true_range)


def exposure_from_functions(gti: Any, aeff_fn: Any, nodes: np.ndarray, weights: np.ndarray,
                            *, live: float | Any = 1.0, dispersion: Any = None,
                            segment_s: float = 60.0,
                            true_range: tuple[float, float] | None = None) -> ExposureModel:
    """An :class:`ExposureModel` from a function A(E, t) [m²] evaluated at segment centres.

    Parameters
    ----------
    gti : array (G, 2) [s, card time]
    aeff_fn : callable (e_true (K,), t float) -> (K,) [m²]
    nodes, weights : true-energy quadrature [TeV]
    live : float or callable t -> float
        Live-time fraction.
    dispersion : object with ``pdf``/``response`` (e.g. :class:`GaussianLogDispersion`), or
        None for the δ dispersion.
    segment_s : float [s]
    true_range : (float, float) [TeV], optional
        The interval of the quadrature rule (needed with a dispersion).
    """
    seg = segment_edges(np.asarray(gti, np.float64), segment_s)
    mid = 0.5 * (seg[:, 0] + seg[:, 1])
    nodes = np.asarray(nodes, np.float64)
    aeff = np.stack([np.asarray(aeff_fn(nodes, float(t)), np.float64) for t in mid])
    lv = np.asarray([live(float(t)) if callable(live) else float(live) for t in mid])
    if np.any(~(lv > 0) | (lv > 1)):
        raise ExposureError("live-time fractions must lie in (0, 1]")
    j = seg.shape[0]
    return ExposureModel(seg_lo=seg[:, 0], seg_hi=seg[:, 1], live=lv, aeff=aeff, nodes=nodes,
                         weights=np.asarray(weights, np.float64), dispersion=np.zeros(j, int),
                         dispersions=() if dispersion is None else (dispersion,),
                         run=np.full(j, -1), true_range=true_range)


def band_exposure(model: ExposureModel, e_lo: float, e_hi: float, spectrum: Any
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Relative exposure vs time of the reconstructed-energy band [e_lo, e_hi].

    value_j ∝ ℓ_j ∫ Γ(E) A_j(E) R_j(E) dE on the true-energy nodes, for the true-energy
    spectrum ``spectrum`` (anything with ``pdf``); normalised to a maximum of 1 and 0 in the
    gaps between segments.

    Returns
    -------
    edges : array (M+1,) [s]
        Piecewise-constant bins (segments and the gaps between them).
    values : array (M,)
    """
    if not 0 < e_lo < e_hi:
        raise ExposureError(f"band must satisfy 0 < e_lo < e_hi, got [{e_lo!r}, {e_hi!r}] TeV")
    g = np.asarray(spectrum.pdf(model.nodes), np.float64)
    per = (model.values * model.response(e_lo, e_hi)) @ (model.weights * g)
    edges, values = [model.seg_lo[0]], []
    for j in range(model.seg_lo.size):
        if model.seg_lo[j] > edges[-1] + 1e-9:
            edges.append(model.seg_lo[j])
            values.append(0.0)
        edges.append(model.seg_hi[j])
        values.append(per[j])
    values = np.asarray(values)
    top = values.max()
    if not top > 0:
        raise ExposureError(f"the band [{e_lo:g}, {e_hi:g}] TeV has zero exposure")
    return np.asarray(edges), values / top
