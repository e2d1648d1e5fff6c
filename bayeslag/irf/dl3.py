"""Instrument response functions of GADF DL3 runs (H.E.S.S. DL3 DR1 and alike).

Which library serves what, and why:

* **gammapy** reads and evaluates the IRF tables: :class:`gammapy.irf.EffectiveAreaTable2D`
  (HDU ``AEFF``, A_eff(E_true, offset) [m²]) and :class:`gammapy.irf.EnergyDispersion2D`
  (HDU ``EDISP``, dP/dμ(E_true, μ = E'/E_true, offset)). gammapy is the reference
  implementation of the GADF formats, knows their axis conventions (bin edges vs nodes, units,
  interpolation in log energy) and is pinned in pyproject.toml; re-implementing those readers
  would duplicate it and risk subtle convention errors.
* **astropy** handles FITS headers and GTI tables (``astropy.io.fits``), times
  (``astropy.time``: MJDREFI/MJDREFF + TIME in TIMESYS = TT) and coordinates
  (``astropy.coordinates``: the source's offset from the pointing, and its zenith angle through
  a run in :mod:`bayeslag.irf.exposure`).

Units exist only here, at the edge: every public method takes and returns plain float64
arrays in TeV, m², degrees and seconds.

The H.E.S.S. DR1 files give one table per run (at the run's mean zenith); the offset at which
the tables are read is the angular distance of the source (``RA_OBJ``/``DEC_OBJ``, or a given
position) from the pointing (``RA_PNT``/``DEC_PNT``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "HESS_SITE",
    "IRFFileError",
    "RunIRF",
    "read_run_irf",
    "read_run_irfs",
]

#: H.E.S.S. site (latitude [deg], longitude [deg], height [m]), used when a file has no
#: GEOLAT/GEOLON/ALTITUDE: the values of the H.E.S.S. DL3 DR1 headers (Khomas Highland, Namibia,
#: H.E.S.S. collaboration, DL3 DR1 release notes, 2018).
HESS_SITE = (-23.27178, 16.50022, 1835.0)

_MIGRA_POINTS = 2001  # fine migra grid for the response integral R(E) = ∫ D dE'


class IRFFileError(ValueError):
    """A DL3 file without the HDU or header keyword the IRF analysis needs."""


def _header_value(header: Any, key: str, path: Path, hdu: str) -> float:
    if key not in header:
        raise IRFFileError(f"{path}: HDU '{hdu}' has no header keyword {key}")
    return float(header[key])


@dataclass(frozen=True, eq=False)
class RunIRF:
    """One DL3 run: its times, pointing, live-time fraction and IRFs at the source offset.

    Attributes
    ----------
    path : str
    obs_id : int
    mjdref : float [MJD, ``timesys``]
    timesys : str
    tstart, tstop : float [s since MJDREF]
    gti : array (G, 2) [s since MJDREF]
        Good-time intervals (GTI HDU; [TSTART, TSTOP] when the HDU has no rows).
    deadc : float
        Live-time fraction LIVETIME/ONTIME (header DEADC).
    ra_pnt, dec_pnt, ra_obj, dec_obj : float [deg]
    offset_deg : float
        Source offset from the pointing at which the IRFs are read.
    site : (float, float, float)
        Observatory latitude [deg], longitude [deg], height [m].
    site_source : str
        ``'header'`` (GEOLAT/GEOLON/ALTITUDE) or ``'HESS_SITE default'``.
    zenith_header_deg : float or None
        ZENITH of the AEFF header (mean zenith of the pointing), for checks.
    aeff, edisp : gammapy objects
        The tables as read (kept for inspection; use the methods below).
    """

    path: str
    obs_id: int
    mjdref: float
    timesys: str
    tstart: float
    tstop: float
    gti: np.ndarray
    deadc: float
    ra_pnt: float
    dec_pnt: float
    ra_obj: float
    dec_obj: float
    offset_deg: float
    site: tuple[float, float, float]
    site_source: str
    zenith_header_deg: float | None
    aeff: Any
    edisp: Any

    def effective_area(self, e_true: Any) -> np.ndarray:
        """A_eff(E_true) at the source offset [m²] (0 outside the table)."""
        import astropy.units as u

        e = np.asarray(e_true, dtype=np.float64)
        val = self.aeff.evaluate(energy_true=e * u.TeV, offset=self.offset_deg * u.deg)
        out = np.asarray(val.to_value(u.m ** 2), dtype=np.float64)
        return np.where(np.isfinite(out) & (out > 0), out, 0.0)

    def migration_pdf(self, migra: Any, e_true: Any) -> np.ndarray:
        """dP/dμ (μ = E'/E_true) at the source offset, broadcasting ``migra`` and ``e_true``."""
        import astropy.units as u

        m, e = np.broadcast_arrays(np.asarray(migra, np.float64), np.asarray(e_true, np.float64))
        val = self.edisp.evaluate(energy_true=e * u.TeV, migra=m,
                                  offset=self.offset_deg * u.deg)
        out = np.asarray(u.Quantity(val).to_value(u.one), dtype=np.float64)
        lo, hi = self.migra_range
        return np.where(np.isfinite(out) & (out > 0) & (m >= lo) & (m <= hi), out, 0.0)

    @property
    def migra_range(self) -> tuple[float, float]:
        """The migra range of the EDISP table."""
        edges = self.edisp.axes["migra"].edges
        return float(edges[0]), float(edges[-1])

    def pdf(self, e_reco: Any, e_true: Any) -> np.ndarray:
        """D(E' | E) [TeV^-1] = (dP/dμ)(E'/E) / E, broadcasting."""
        e_reco = np.asarray(e_reco, np.float64)
        e_true = np.asarray(e_true, np.float64)
        return self.migration_pdf(e_reco / e_true, e_true) / e_true

    def response(self, e_lo: float, e_hi: float, e_true: Any) -> np.ndarray:
        """R(E) = ∫_{e_lo}^{e_hi} D(E' | E) dE' (trapezoid on a 2001-point migra grid)."""
        e_true = np.asarray(e_true, np.float64).reshape(-1)
        lo, hi = self.migra_range
        out = np.empty_like(e_true)
        for i, e in enumerate(e_true):
            a, b = max(e_lo / e, lo), min(e_hi / e, hi)
            if b <= a:
                out[i] = 0.0
                continue
            m = np.linspace(a, b, _MIGRA_POINTS)
            out[i] = np.trapezoid(self.migration_pdf(m, e), m)
        return out


def _check_hdus(path: Path, names: set[str]) -> None:
    for hdu, what in (("EVENTS", "event list"), ("AEFF", "effective area"),
                      ("EDISP", "energy dispersion")):
        if hdu not in names:
            raise IRFFileError(f"{path}: no HDU '{hdu}' ({what}) found; the IRF analysis needs "
                               "EVENTS, GTI, AEFF and EDISP")


def read_run_irf(path: str | os.PathLike[str], *,
                 source_position: tuple[float, float] | None = None) -> RunIRF:
    """Read the header, GTIs and IRFs of one DL3 run.

    Parameters
    ----------
    path : str or Path
        A GADF DL3 file with EVENTS, GTI, AEFF and EDISP HDUs.
    source_position : (ra, dec) [deg], optional
        Default: the header's RA_OBJ/DEC_OBJ.

    Returns
    -------
    RunIRF

    Raises
    ------
    IRFFileError
        One line naming the file and the missing HDU or keyword.
    """
    import warnings

    import astropy.units as u
    from astropy.coordinates import SkyCoord
    from astropy.io import fits
    from gammapy.irf import EffectiveAreaTable2D, EnergyDispersion2D

    p = Path(path)
    if not p.is_file():
        raise IRFFileError(f"{p}: DL3 file not found")
    with fits.open(p, memmap=False) as hdul:
        names = {h.name.upper() for h in hdul}
        _check_hdus(p, names)
        hdr = hdul["EVENTS"].header
        vals = {k: _header_value(hdr, k, p, "EVENTS")
                for k in ("RA_PNT", "DEC_PNT", "TSTART", "TSTOP", "MJDREFI", "MJDREFF")}
        if "DEADC" in hdr:
            deadc = float(hdr["DEADC"])
        elif "LIVETIME" in hdr and "ONTIME" in hdr and float(hdr["ONTIME"]) > 0:
            deadc = float(hdr["LIVETIME"]) / float(hdr["ONTIME"])
        else:
            raise IRFFileError(f"{p}: HDU 'EVENTS' has neither DEADC nor LIVETIME/ONTIME")
        if not 0.0 < deadc <= 1.0:
            raise IRFFileError(f"{p}: DEADC = {deadc!r} is not a live-time fraction in (0, 1]")
        if source_position is None:
            ra_obj = _header_value(hdr, "RA_OBJ", p, "EVENTS")
            dec_obj = _header_value(hdr, "DEC_OBJ", p, "EVENTS")
        else:
            ra_obj, dec_obj = (float(x) for x in source_position)
        if all(k in hdr for k in ("GEOLAT", "GEOLON", "ALTITUDE")):
            site = (float(hdr["GEOLAT"]), float(hdr["GEOLON"]), float(hdr["ALTITUDE"]))
            site_source = "header"
        else:
            site, site_source = HESS_SITE, "HESS_SITE default"
        timesys = str(hdr.get("TIMESYS", "TT")).strip().upper()
        obs_id = int(hdr.get("OBS_ID", -1))
        if "GTI" in names and hdul["GTI"].data is not None and len(hdul["GTI"].data):
            g = hdul["GTI"].data
            gti = np.stack([np.asarray(g["START"], np.float64),
                            np.asarray(g["STOP"], np.float64)], axis=1)
        else:
            gti = np.asarray([[vals["TSTART"], vals["TSTOP"]]], dtype=np.float64)
        zen = hdul["AEFF"].header.get("ZENITH")
    with warnings.catch_warnings():
        # gammapy/astropy may note non-standard header units of the DR1 files; the tables'
        # values are unaffected and the units are converted explicitly below
        warnings.simplefilter("ignore", u.UnitsWarning)
        aeff = EffectiveAreaTable2D.read(p, hdu="AEFF")
        edisp = EnergyDispersion2D.read(p, hdu="EDISP")
    pnt = SkyCoord(vals["RA_PNT"] * u.deg, vals["DEC_PNT"] * u.deg)
    src = SkyCoord(ra_obj * u.deg, dec_obj * u.deg)
    offset = float(pnt.separation(src).deg)
    return RunIRF(path=str(p), obs_id=obs_id, mjdref=vals["MJDREFI"] + vals["MJDREFF"],
                  timesys=timesys, tstart=vals["TSTART"], tstop=vals["TSTOP"], gti=gti,
                  deadc=deadc, ra_pnt=vals["RA_PNT"], dec_pnt=vals["DEC_PNT"],
                  ra_obj=ra_obj, dec_obj=dec_obj, offset_deg=offset, site=site,
                  site_source=site_source,
                  zenith_header_deg=None if zen is None else float(zen),
                  aeff=aeff, edisp=edisp)


def read_run_irfs(paths: Any, *, source_position: tuple[float, float] | None = None
                  ) -> tuple[RunIRF, ...]:
    """:func:`read_run_irf` for several runs, ordered by TSTART; they must share MJDREF.

    Raises
    ------
    IRFFileError
        For an empty list, a file that cannot be used, or runs on different MJDREF / TIMESYS.
    """
    runs = [read_run_irf(p, source_position=source_position) for p in paths]
    if not runs:
        raise IRFFileError("no DL3 runs given")
    runs.sort(key=lambda r: r.tstart)
    first = runs[0]
    for r in runs[1:]:
        if abs(r.mjdref - first.mjdref) * 86400.0 > 1e-6 or r.timesys != first.timesys:
            raise IRFFileError(f"{r.path}: MJDREF/TIMESYS {r.mjdref!r}/{r.timesys} differ from "
                               f"{first.mjdref!r}/{first.timesys} of {first.path}")
    return tuple(runs)
