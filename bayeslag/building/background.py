"""Background estimates for a source card: reflected regions, off-source annulus, off-pulse.

Reflected regions serve IACT DL3 runs, the annulus and the off-pulse interval LAT lists.

Each estimator counts OFF events in the same energy band (and, except off-pulse, the same time
window) as the ON selection and scales them by the ratio α of ON to OFF acceptance:

* **reflected** (:func:`reflected_background`, IACT DL3 runs): per run, N OFF circles of the ON
  radius at the same offset from the pointing position (``RA_PNT``/``DEC_PNT`` of the run's
  EVENTS header) as the source, rotated around the pointing, spaced evenly and not touching the
  ON circle or each other; α = 1/N per run (equal acceptance at equal offset: the radial
  acceptance of an IACT camera). Runs are summed: b = Σ α_r N_off,r.
* **annulus** (:func:`annulus_background`, LAT lists): events at r_in(E) ≤ separation ≤ r_out
  from the burst, with r_in(E) = max(inner, r_on(E)) so that the annulus never overlaps the
  (energy-dependent) ON region; each OFF event counts α(E) = Ω_on(E)/Ω_annulus(E) (solid angles
  of caps, 2π(1 − cos r)). Assumes an isotropic background over the annulus with the same
  spectrum; the ~5 % of burst photons beyond a K = 1.6 PSF radius leak into it at low energy.
* **off-pulse** (:func:`off_pulse_background`): events of the ON region (same radius per
  energy) in an interval outside the time window, α = Δt_on/Δt_off (constant exposure assumed,
  which for the LAT holds only over short intervals).

The expected background b in the ON selection has the Poisson uncertainty
σ_b = sqrt(Σ α_j²) of the OFF counts; the background fraction is b / N_on with σ = σ_b / N_on
(N_on taken as fixed). The background spectrum is a power law fitted to the OFF energies
(weighted by α_j for the annulus, so that it is the spectrum expected in the ON region).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from bayeslag.building.selection import BuildError
from bayeslag.building.spectra import SpectralFit, fit_spectrum
from bayeslag.events import EventList, Selection, angular_separation_deg, read_events

__all__ = [
    "BACKGROUND_METHODS",
    "BackgroundEstimate",
    "annulus_background",
    "estimate_from_counts",
    "off_pulse_background",
    "offset_position",
    "pointing_position",
    "position_angle_deg",
    "reflected_background",
    "reflected_regions",
]

#: Background methods of :func:`bayeslag.building.pipeline.build_source`.
BACKGROUND_METHODS = ("reflected", "annulus", "off-pulse", "none")


class BackgroundEstimate(NamedTuple):
    """A background estimate in the ON selection of the fit band.

    Attributes
    ----------
    method : str
        One of :data:`BACKGROUND_METHODS`.
    num_on : int
        ON events (fit band).
    num_off : int
        OFF events.
    alpha : float
        Mean ON/OFF scale, expected / num_off (0 without OFF events).
    expected, expected_err : float
        Expected background counts in the ON selection and their 1σ Poisson uncertainty.
    fraction, fraction_err : float
        expected / num_on and its 1σ uncertainty.
    spectrum : SpectralFit or None
        Power law fitted to the OFF energies (None with fewer than 2 OFF events).
    per_run : tuple of dict
        Reflected regions: obs_id, path, num_on, num_off, num_regions, alpha, expected, offset.
    notes : tuple of str
    """

    method: str
    num_on: int
    num_off: int
    alpha: float
    expected: float
    expected_err: float
    fraction: float
    fraction_err: float
    spectrum: SpectralFit | None
    per_run: tuple[dict[str, Any], ...] = ()
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """A plain dict (the spectrum as its own dict)."""
        out = self._asdict()
        out["spectrum"] = None if self.spectrum is None else self.spectrum.to_dict()
        out["per_run"] = [dict(r) for r in self.per_run]
        out["notes"] = list(self.notes)
        return out


def estimate_from_counts(method: str, num_on: int, off_energies: Any, off_alpha: Any,
                         band: tuple[float, float], *, per_run: Sequence[dict[str, Any]] = (),
                         notes: Sequence[str] = ()) -> BackgroundEstimate:
    """A :class:`BackgroundEstimate` from the ON count and the OFF events with their α.

    Parameters
    ----------
    method : str
    num_on : int
    off_energies : array_like [TeV]
        Energies of the OFF events.
    off_alpha : array_like
        α of each OFF event (ON/OFF acceptance ratio).
    band : (float, float) [TeV]
        The energy band the OFF spectrum is fitted on.
    per_run, notes : optional
        Carried into the estimate.

    Returns
    -------
    BackgroundEstimate
    """
    e = np.asarray(off_energies, dtype=np.float64)
    a = np.asarray(off_alpha, dtype=np.float64)
    expected = float(np.sum(a))
    err = float(math.sqrt(np.sum(a * a)))
    if num_on < 1:
        raise BuildError(f"background: no ON events to compare {e.size} OFF events with",
                         field="background")
    spectrum = None
    notes = list(notes)
    if e.size >= 2:
        equal = bool(np.all(a == a[0]))
        spectrum = fit_spectrum(e, *band, "power_law", weights=None if equal else a)
    else:
        notes.append(f"{e.size} OFF events: no background spectrum fitted")
    return BackgroundEstimate(method=method, num_on=int(num_on), num_off=int(e.size),
                              alpha=expected / e.size if e.size else 0.0, expected=expected,
                              expected_err=err, fraction=expected / num_on,
                              fraction_err=err / num_on, spectrum=spectrum,
                              per_run=tuple(per_run), notes=tuple(notes))


# ----------------------------------------------------------------------------------------------
# spherical geometry


def position_angle_deg(ra1: float, dec1: float, ra2: float, dec2: float) -> float:
    """Position angle [deg, east of north] of point 2 seen from point 1 (degrees in)."""
    r1, d1, r2, d2 = (math.radians(x) for x in (ra1, dec1, ra2, dec2))
    dra = r2 - r1
    return math.degrees(math.atan2(math.sin(dra) * math.cos(d2),
                                   math.cos(d1) * math.sin(d2)
                                   - math.sin(d1) * math.cos(d2) * math.cos(dra)))


def offset_position(ra: float, dec: float, pa_deg: float, dist_deg: float
                    ) -> tuple[float, float]:
    """The point ``dist_deg`` from (ra, dec) at position angle ``pa_deg`` (degrees)."""
    r1, d1, pa, d = (math.radians(x) for x in (ra, dec, pa_deg, dist_deg))
    d2 = math.asin(math.sin(d1) * math.cos(d) + math.cos(d1) * math.sin(d) * math.cos(pa))
    r2 = r1 + math.atan2(math.sin(pa) * math.sin(d) * math.cos(d1),
                         math.cos(d) - math.sin(d1) * math.sin(d2))
    return math.degrees(r2) % 360.0, math.degrees(d2)


def reflected_regions(ra_pnt: float, dec_pnt: float, ra_src: float, dec_src: float,
                      radius_deg: float, *, gap_deg: float = 0.0) -> list[tuple[float, float]]:
    """Centres [deg] of the reflected OFF circles of a source seen from a pointing position.

    The source is rotated around the pointing by multiples of Δφ = 2π/(N + 1), with N the
    largest count for which neighbouring circles of ``radius_deg`` stay ``gap_deg`` apart
    (centres at least 2 r + gap apart on the sphere: cos s = cos²θ + sin²θ cos Δφ at offset θ).

    Raises
    ------
    BuildError
        The source lies closer to the pointing than 2 r + gap (no OFF circle fits).
    """
    theta = math.radians(float(angular_separation_deg(ra_pnt, dec_pnt, ra_src, dec_src)))
    sep = math.radians(2.0 * radius_deg + gap_deg)
    if theta <= 0 or math.sin(theta) ** 2 <= 0:
        raise BuildError("reflected regions: the source is at the pointing position; no OFF "
                         "region can be reflected", field="background")
    cos_dphi = (math.cos(sep) - math.cos(theta) ** 2) / math.sin(theta) ** 2
    if cos_dphi <= -1.0:
        raise BuildError(f"reflected regions: the source is {math.degrees(theta):.4g} deg from "
                         f"the pointing, too close for OFF circles of {radius_deg:g} deg (an "
                         f"offset above {radius_deg:g} deg is needed)", field="background")
    dphi_min = math.acos(min(1.0, cos_dphi))
    n = math.floor(2.0 * math.pi / dphi_min + 1e-12) - 1
    if n < 1:
        raise BuildError(f"reflected regions: no OFF circle of {radius_deg:g} deg fits at "
                         f"offset {math.degrees(theta):.4g} deg", field="background")
    step = 360.0 / (n + 1)
    pa0 = position_angle_deg(ra_pnt, dec_pnt, ra_src, dec_src)
    offset = math.degrees(theta)
    return [offset_position(ra_pnt, dec_pnt, pa0 + k * step, offset) for k in range(1, n + 1)]


def pointing_position(path: str | os.PathLike[str]) -> tuple[float, float]:
    """``RA_PNT``/``DEC_PNT`` [deg] of a DL3 run's EVENTS header (astropy.io.fits)."""
    from astropy.io import fits

    header = fits.getheader(path, "EVENTS")
    try:
        return float(header["RA_PNT"]), float(header["DEC_PNT"])
    except KeyError:
        raise BuildError(f"{path}: no RA_PNT/DEC_PNT in the EVENTS header; reflected regions "
                         "need the pointing position", field="background") from None


def _time_energy_keep(events: EventList, selection: Selection, band: tuple[float, float],
                      window: tuple[float, float] | None) -> np.ndarray:
    offset = selection.reference_offset(events)
    keep = (events.energy >= band[0]) & (events.energy <= band[1])
    if window is not None:
        keep &= (events.time - offset >= window[0]) & (events.time - offset <= window[1])
    return keep


def reflected_background(paths: Sequence[str | os.PathLike[str]], selection: Selection,
                         band: tuple[float, float], *, gap_deg: float = 0.0
                         ) -> BackgroundEstimate:
    """Reflected-region background of DL3 runs in the ON selection of ``band``, run by run.

    Parameters
    ----------
    paths : sequence of path
        The DL3 run files (each read again with its header's pointing position).
    selection : Selection
        The ON selection: a fixed ``on_radius_deg`` is required; centre, reference time and
        time window as for the ON events.
    band : (float, float) [TeV]
    gap_deg : float
        Extra distance between neighbouring circles.

    Returns
    -------
    BackgroundEstimate
        With one ``per_run`` entry per file.
    """
    if selection.on_radius_deg is None:
        raise BuildError("reflected regions need a fixed ON radius (on_radius_deg)",
                         field="on_radius_deg")
    r = selection.on_radius_deg
    per_run = []
    off_e: list[np.ndarray] = []
    off_a: list[np.ndarray] = []
    num_on = 0
    for p in paths:
        events = read_events(p)
        if events.ra is None or events.dec is None:
            raise BuildError(f"{p}: no RA/DEC columns; reflected regions need event "
                             "directions", field="background")
        ra_pnt, dec_pnt = pointing_position(p)
        ra0, dec0 = selection.centre(events)
        keep = _time_energy_keep(events, selection, band, selection.t_window)
        ra, dec, en = events.ra[keep], events.dec[keep], events.energy[keep]
        on = int(np.count_nonzero(angular_separation_deg(ra, dec, ra0, dec0) <= r))
        regions = reflected_regions(ra_pnt, dec_pnt, ra0, dec0, r, gap_deg=gap_deg)
        in_off = np.zeros(en.shape, dtype=bool)
        for c_ra, c_dec in regions:
            in_off |= angular_separation_deg(ra, dec, c_ra, c_dec) <= r
        alpha = 1.0 / len(regions)
        n_off = int(np.count_nonzero(in_off))
        off_e.append(en[in_off])
        off_a.append(np.full(n_off, alpha))
        num_on += on
        per_run.append({"obs_id": events.meta.obs_id, "path": str(p), "num_on": on,
                        "num_off": n_off, "num_regions": len(regions), "alpha": alpha,
                        "expected": alpha * n_off,
                        "offset_deg": float(angular_separation_deg(ra_pnt, dec_pnt, ra0,
                                                                   dec0))})
    return estimate_from_counts("reflected", num_on, np.concatenate(off_e),
                                np.concatenate(off_a), band, per_run=per_run,
                                notes=[f"reflected regions of {r:g} deg in {len(per_run)} runs, "
                                       "alpha = 1/N_regions per run"])


def _cap(r_deg: np.ndarray | float) -> np.ndarray:
    return 2.0 * np.pi * (1.0 - np.cos(np.radians(r_deg)))


def annulus_background(events: EventList, selection: Selection, band: tuple[float, float],
                       num_on: int, *, inner_deg: float = 5.0, outer_deg: float = 10.0
                       ) -> BackgroundEstimate:
    """Off-source annulus background in the ON selection of ``band`` (see module doc).

    Parameters
    ----------
    events : EventList
        The whole list (times in its own frame); the time window and band are applied here.
    selection : Selection
        The ON selection (fixed or energy-dependent radius).
    band : (float, float) [TeV]
    num_on : int
        ON events of the fit band.
    inner_deg, outer_deg : float [deg]
        Annulus radii; at each energy the inner one is raised to the ON radius.

    Returns
    -------
    BackgroundEstimate
    """
    if not 0 <= inner_deg < outer_deg <= 180:
        raise BuildError(f"annulus: expected 0 <= inner < outer <= 180 deg, got "
                         f"{inner_deg!r}:{outer_deg!r}", field="annulus")
    if events.ra is None or events.dec is None:
        raise BuildError("annulus background: the list has no RA/DEC columns",
                         field="background")
    ra0, dec0 = selection.centre(events)
    keep = _time_energy_keep(events, selection, band, selection.t_window)
    en = events.energy[keep]
    sep = angular_separation_deg(events.ra[keep], events.dec[keep], ra0, dec0)
    r_on = selection.on_radius(en)
    r_in = np.maximum(inner_deg, r_on)
    if np.any(r_in >= outer_deg):
        raise BuildError(f"annulus: the ON radius reaches {float(r_on.max()):.4g} deg, not "
                         f"below the outer radius {outer_deg:g} deg", field="annulus")
    off = (sep >= r_in) & (sep <= outer_deg)
    alpha = _cap(r_on[off]) / (_cap(outer_deg) - _cap(r_in[off]))
    return estimate_from_counts(
        "annulus", num_on, en[off], alpha, band,
        notes=[f"off-source annulus max({inner_deg:g}, r_on(E)) - {outer_deg:g} deg, "
               "alpha(E) = solid-angle ratio; isotropic background assumed"])


def off_pulse_background(events: EventList, selection: Selection, band: tuple[float, float],
                         num_on: int, off_window: tuple[float, float]) -> BackgroundEstimate:
    """Off-pulse background: ON-region events in ``off_window`` [s, relative to the reference].

    α = (t_window width) / (off_window width); the two intervals must not overlap.

    Returns
    -------
    BackgroundEstimate
    """
    if selection.t_window is None:
        raise BuildError("off-pulse background needs a time window (t_window)",
                         field="t_window")
    lo, hi = (float(v) for v in off_window)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise BuildError(f"off_pulse: expected low < high [s], got {lo!r}:{hi!r}",
                         field="off_pulse")
    w_lo, w_hi = selection.t_window
    if lo < w_hi and w_lo < hi:
        raise BuildError(f"off_pulse {lo!r}:{hi!r} s overlaps the time window {w_lo!r}:"
                         f"{w_hi!r} s", field="off_pulse")
    keep = _time_energy_keep(events, selection, band, (lo, hi))
    en = events.energy[keep]
    if selection.has_region:
        if events.ra is None or events.dec is None:
            raise BuildError("off-pulse background: the list has no RA/DEC columns for the ON "
                             "region", field="background")
        ra0, dec0 = selection.centre(events)
        sep = angular_separation_deg(events.ra[keep], events.dec[keep], ra0, dec0)
        inside = sep <= selection.on_radius(en)
        en = en[inside]
    t_min, t_max = float(events.time.min()), float(events.time.max())
    offset = selection.reference_offset(events)
    if lo + offset < t_min or hi + offset > t_max:
        raise BuildError(f"off_pulse {lo!r}:{hi!r} s is not inside the data's time range "
                         f"[{t_min - offset!r}, {t_max - offset!r}] s relative to the "
                         "reference", field="off_pulse")
    alpha = (w_hi - w_lo) / (hi - lo)
    return estimate_from_counts(
        "off-pulse", num_on, en, np.full(en.shape, alpha), band,
        notes=[f"off-pulse interval {lo:g}:{hi:g} s, alpha = {alpha:.6g} (time ratio; "
               "constant exposure assumed)"])
