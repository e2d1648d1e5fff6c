"""Per-run IRF data sets of DL3 runs: each run its own window, exposure and template.

A lag analysis of IACT runs (≈ 28 min each, separated by gaps) treats every run as its own data
set and combines the runs by summing −2 ln L(λ) (same source, same κ_*): one window over all
runs would let a large shift slide one run's light curve onto another's and fit (a multi-modal
profile with spurious minima at λ ~ ± run spacing / E).

:func:`irf_sources_per_run` builds, for each run r,

* the card: window [first GTI start, last GTI stop] of the run in *run time* (file time −
  TSTART_r), the reconstructed fit band, the true-energy spectrum index, the run's background;
* the template C_r(t), from the run's own template-band photons through a caller-supplied
  ``template_builder`` (e.g. :func:`bayeslag.building.templates.build_template`, which sits in a
  higher tier and is therefore passed in, not imported), exposure-corrected with the relative
  exposure of the template band (:func:`bayeslag.irf.exposure.band_exposure`, A_eff(E, t)
  through the run's zenith, R(E) of the template band, the true spectrum);
* the :class:`~bayeslag.irf.likelihood.IRFSource` and :class:`~bayeslag.irf.likelihood.IRFData`
  of the fit-band events;
* optionally the *naive* counterpart: the card with the template built from the same photons
  without exposure correction, and its :class:`bayeslag.likelihood.EventData` (the paper's
  likelihood, no IRF).

The exposure model of all runs is built once (zenith interpolation between the runs' tables,
:mod:`bayeslag.irf.exposure`) and cut per run. ``irf_lag_limits`` combines the results
(``[(d.data, d.source) for d in sets]``); ``bayeslag.frequentist.lag_limits`` the naive ones.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from bayeslag.irf.dl3 import RunIRF, read_run_irfs
from bayeslag.irf.exposure import (
    ExposureModel,
    band_exposure,
    exposure_from_runs,
    log_gauss_legendre,
)
from bayeslag.irf.likelihood import IRFData, IRFSource, irf_event_data, irf_source_from_exposure
from bayeslag.sources import PowerLaw, SourceCard

__all__ = ["RunDataSet", "irf_sources_per_run", "run_exposure"]


class RunSetError(ValueError):
    """Bad input to :func:`irf_sources_per_run`."""


class RunDataSet(NamedTuple):
    """One run's data set.

    Attributes
    ----------
    obs_id : int
    reference : float [s since MJDREF]
        File time of run time 0 (the run's TSTART).
    source : IRFSource
    data : IRFData
    num_template : int
        Template-band photons the template was built from.
    template_info : dict
        What the builder reported (``{}`` if it returned only a template).
    naive_card : SourceCard or None
        The card with the template built without exposure correction (no-IRF analysis).
    naive_data : bayeslag.likelihood.EventData or None
    e_fit : (float, float) [TeV]
        The run's reconstructed fit band.
    e_template : (float, float) [TeV]
        The run's reconstructed template band.
    """

    obs_id: int
    reference: float
    source: IRFSource
    data: IRFData
    num_template: int
    template_info: dict
    naive_card: SourceCard | None
    naive_data: Any
    e_fit: tuple[float, float]
    e_template: tuple[float, float]


def run_exposure(exposure: ExposureModel, run: int, reference: float) -> ExposureModel:
    """The segments of run index ``run`` of an exposure model, times shifted to ``reference``.

    ``exposure`` must have been built with reference 0 (file times) or any reference; the
    result has card time = file time − ``reference``.
    """
    keep = np.asarray(exposure.run) == int(run)
    if not np.any(keep):
        raise RunSetError(f"run index {run} has no exposure segment")
    shift = exposure.reference - float(reference)

    def k(a):
        return None if a is None else np.asarray(a)[keep]

    return dataclasses.replace(
        exposure, seg_lo=exposure.seg_lo[keep] + shift, seg_hi=exposure.seg_hi[keep] + shift,
        live=exposure.live[keep], aeff=exposure.aeff[keep],
        dispersion=exposure.dispersion[keep], run=exposure.run[keep],
        zenith_deg=k(exposure.zenith_deg), reference=float(reference))


def _unpack_template(out: Any) -> tuple[Any, dict]:
    if isinstance(out, tuple) and len(out) == 2 and isinstance(out[1], dict):
        return out[0], dict(out[1])
    return out, {}


def _per_run(value: Any, n: int, name: str) -> list:
    if isinstance(value, (list, tuple, np.ndarray)):
        if len(value) != n:
            raise RunSetError(f"{name}: expected one value per run ({n}), got {len(value)}")
        return list(value)
    return [value] * n


def irf_sources_per_run(runs: Sequence[Any], time: Any, energy: Any, *,
                        fit_band: tuple[float, float], template_band: tuple[float, float],
                        template_builder: Callable[..., Any], spectrum_index: float,
                        redshift: float, background_fraction: float | Sequence[float] = 0.0,
                        background_index: float = 2.7,
                        fit_e_min: float | Sequence[float] | None = None,
                        template_e_min: float | Sequence[float] | None = None,
                        e_true_range: tuple[float, float] | None = None,
                        segment_s: float = 60.0, num_nodes: int = 288,
                        nodes_per_panel: int = 8, event_nodes: int | None = 6,
                        zenith_interpolation: bool = True, order: int = 1,
                        name: str = "run", naive: bool = True,
                        min_template: int = 5, on_sparse: str = "raise"
                        ) -> tuple[RunDataSet, ...]:
    """IRF data sets of DL3 runs, one per run, each with its own exposure-corrected template.

    Parameters
    ----------
    runs : sequence of RunIRF or paths
        The DL3 runs (sorted by TSTART).
    time : array (N,) [s since MJDREF]
        File times of the selected (ON-region) events of all runs; events are assigned to the
        run whose [TSTART, TSTOP] holds them.
    energy : array (N,) [TeV]
        Reconstructed energies.
    fit_band : (float, float) [TeV]
        Reconstructed band of the lag fit.
    template_band : (float, float) [TeV]
        Reconstructed band of the template photons (must not overlap the fit band).
    template_builder : callable
        ``template_builder(times, t_min, t_max, exposure)`` → template, or (template, info);
        ``exposure`` is the band's relative exposure (edges, values) in run time, or None for
        the naive template. E.g. ``lambda t, a, b, x: build_template(t, "kde", a, b,
        exposure=x)`` (:func:`bayeslag.building.templates.build_template`).
    spectrum_index : float
        True-energy photon index of the source (the template band's exposure weighting and Γ
        of the fit).
    redshift : float
    background_fraction : float or sequence (one per run)
        Hadron background fraction of the fit band (e.g. from reflected regions); 0: none.
    background_index : float
        Power-law index of the background in reconstructed energy.
    fit_e_min : float or sequence, optional
        Lower edge of each run's fit band (e.g. max(fit_band[0], the run's safe threshold));
        default ``fit_band[0]``.
    template_e_min : float or sequence, optional
        Lower edge of each run's template band (e.g. max(template_band[0], the run's safe
        threshold)); default ``template_band[0]``. A run whose edge is ≥ ``template_band[1]``
        has no template band (see ``on_sparse``).
    e_true_range : (float, float) [TeV], optional
        True-energy range of the fit's quadrature; default (E'_min / 2, 2 E'_max) of the
        widest fit band.
    segment_s, num_nodes, nodes_per_panel, zenith_interpolation, order
        As in :func:`bayeslag.irf.likelihood.irf_source`.
    event_nodes : int or None
        Per-event Gauss rule (:func:`bayeslag.irf.likelihood.irf_event_data`).
    name : str
        Prefix of the cards' names (``{name}_{obs_id}``).
    naive : bool
        Also build the no-IRF card and EventData.
    min_template : int
        Fewest template-band photons a run must have.
    on_sparse : {'raise', 'skip'}
        What to do with a run with fewer than ``min_template`` template-band photons (e.g. a
        high-zenith run whose threshold lies above the template band): an error, or leave the
        run out (compare the returned ``obs_id`` with the runs given).

    Returns
    -------
    tuple of RunDataSet
        One per run used, in TSTART order.
    """
    from bayeslag.events import EventList
    from bayeslag.likelihood import event_data

    if on_sparse not in ("raise", "skip"):
        raise RunSetError(f"on_sparse must be 'raise' or 'skip', got {on_sparse!r}")
    runs = tuple(runs)
    if not all(isinstance(r, RunIRF) for r in runs):
        runs = read_run_irfs(runs)
    t_all = np.asarray(time, np.float64).reshape(-1)
    e_all = np.asarray(energy, np.float64).reshape(-1)
    if t_all.shape != e_all.shape:
        raise RunSetError(f"time and energy differ in length: {t_all.size} vs {e_all.size}")
    f_lo, f_hi = (float(x) for x in fit_band)
    b_lo, b_hi = (float(x) for x in template_band)
    if not (0 < f_lo < f_hi and 0 < b_lo < b_hi):
        raise RunSetError(f"fit_band {fit_band} and template_band {template_band} must be "
                          "(low, high) with 0 < low < high [TeV]")
    if b_lo < f_hi and f_lo < b_hi:
        raise RunSetError(f"template_band {template_band} overlaps fit_band {fit_band} TeV")
    e_mins = [f_lo if v is None else float(v) for v in _per_run(fit_e_min, len(runs),
                                                                 "fit_e_min")]
    for r, v in zip(runs, e_mins, strict=True):
        if not f_lo <= v < f_hi:
            raise RunSetError(f"fit_e_min of run {r.obs_id} = {v!r} TeV must lie in "
                              f"[{f_lo!r}, {f_hi!r}) TeV")
    t_mins = [b_lo if v is None else float(v) for v in _per_run(template_e_min, len(runs),
                                                                "template_e_min")]
    for r, v in zip(runs, t_mins, strict=True):
        if not v >= b_lo:
            raise RunSetError(f"template_e_min of run {r.obs_id} = {v!r} TeV is below "
                              f"template_band[0] = {b_lo!r} TeV")
    fracs = [float(f) for f in _per_run(background_fraction, len(runs), "background_fraction")]
    for r, f in zip(runs, fracs, strict=True):
        if not 0.0 <= f < 1.0:
            raise RunSetError(f"background_fraction of run {r.obs_id} = {f!r} must be in [0, 1)")
    lo, hi = e_true_range or (0.5 * min(e_mins), 2.0 * f_hi)
    if not (lo <= min(e_mins) and hi >= f_hi):
        raise RunSetError(f"e_true_range [{lo:g}, {hi:g}] TeV must contain the fit band "
                          f"[{min(e_mins):g}, {f_hi:g}] TeV")
    nodes, weights = log_gauss_legendre(lo, hi, num_nodes, nodes_per_panel)
    ex_all = exposure_from_runs(runs, nodes, weights, reference=0.0, segment_s=segment_s,
                                zenith_interpolation=zenith_interpolation, true_range=(lo, hi))
    # the template band's own true-energy rule (its photons come from lower true energies)
    tb_lo, tb_hi = 0.5 * b_lo, 2.0 * b_hi
    tb_nodes, tb_w = log_gauss_legendre(tb_lo, tb_hi, 96, 8)
    ex_tb = exposure_from_runs(runs, tb_nodes, tb_w, reference=0.0, segment_s=segment_s,
                               zenith_interpolation=zenith_interpolation,
                               true_range=(tb_lo, tb_hi))
    tb_spec = PowerLaw(float(spectrum_index), tb_lo, tb_hi)
    out = []
    for i, r in enumerate(runs):
        ref = float(r.tstart)
        ex_r = run_exposure(ex_all, i, ref)
        t_min, t_max = float(ex_r.seg_lo.min()), float(ex_r.seg_hi.max())
        in_run = (t_all >= r.tstart) & (t_all <= r.tstop)
        t = t_all[in_run] - ref
        e = e_all[in_run]
        in_win = (t >= t_min) & (t <= t_max)
        tb = in_win & (e >= t_mins[i]) & (e < b_hi)
        if int(tb.sum()) < min_template:
            if on_sparse == "skip":
                continue
            raise RunSetError(f"run {r.obs_id}: {int(tb.sum())} template-band photons in "
                              f"[{t_mins[i]:g}, {b_hi:g}) TeV, fewer than min_template = "
                              f"{min_template}")
        edges, values = band_exposure(run_exposure(ex_tb, i, ref), t_mins[i], b_hi, tb_spec)
        template, info = _unpack_template(template_builder(t[tb], t_min, t_max,
                                                           (edges, values)))
        e_lo = e_mins[i]
        bkg = (((("hadrons", fracs[i], PowerLaw(float(background_index), e_lo, f_hi)),))
               if fracs[i] > 0 else ())
        fit = in_win & (e >= e_lo) & (e <= f_hi)
        card = SourceCard(name=f"{name}_{r.obs_id}", title=f"DL3 run {r.obs_id}",
                          instrument="IACT", redshift=float(redshift), t_min=t_min,
                          t_max=t_max, e_min=e_lo, e_max=f_hi, num_events=int(fit.sum()),
                          e_ref=0.0, template=template,
                          spectrum=PowerLaw(float(spectrum_index), e_lo, f_hi),
                          backgrounds=bkg)
        src = irf_source_from_exposure(card, ex_r, order=order)
        data = irf_event_data((t[fit], e[fit]), src, event_nodes=event_nodes,
                              on_outside="drop")
        n_card = n_data = None
        if naive:
            naive_template, _ = _unpack_template(template_builder(t[tb], t_min, t_max, None))
            n_card = dataclasses.replace(card, template=naive_template)
            n_data = event_data(EventList(time=t[fit], energy=e[fit]), n_card,
                                on_outside="drop")
        out.append(RunDataSet(obs_id=int(r.obs_id), reference=ref, source=src, data=data,
                              num_template=int(tb.sum()), template_info=info,
                              naive_card=n_card, naive_data=n_data, e_fit=(e_lo, f_hi),
                              e_template=(t_mins[i], b_hi)))
    return tuple(out)
