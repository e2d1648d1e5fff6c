"""Event lists: the :class:`EventList` container, its validation, readers, writers and selections.

This layer sits above ``cards`` and below ``physics``/``simulate``: NumPy and astropy only.
Units exist only at the edges (file columns, CSV headers, Quantity arguments). Inside an
:class:`EventList` times are float64 seconds relative to the list's time reference and energies
are float64 TeV::

    absolute time [MJD, meta.timesys] = meta.mjdref + (meta.timeref_s + time) / 86400

``timeref_s`` is the offset already subtracted from the times (written as the OGIP keyword
``TIMEZERO``, which has exactly that meaning: true time = TIME + TIMEZERO).

Formats read by :func:`read_events`:

* GADF DL3 ``EVENTS`` HDUs (H.E.S.S., CTA, ...): ``TIME`` with ``MJDREFI``/``MJDREFF`` (or
  ``MJDREF``), ``TIMESYS``, ``TIMEUNIT`` (default s, the FITS/OGIP default); ``ENERGY`` with its
  ``TUNIT`` (any astropy energy unit, converted to TeV); ``RA``/``DEC`` [deg]; header
  ``OBJECT``, ``INSTRUME``, ``RA_OBJ``, ``DEC_OBJ``, ``OBS_ID``.
* Fermi-LAT FT1 files (``TELESCOP = 'GLAST'``): the same code path; ENERGY is in MeV per its
  ``TUNIT``. Where an FT1 file lacks a keyword the FT1 definition fixes (ENERGY unit MeV,
  MJDREF = 51910 + 7.428703703703703e-4 TT) that definition is used and a note says so.
* CSV (``,``) or TSV (tab) with a header such as ``time [s],energy [MeV]``; units parsed with
  astropy.units, or given as ``time_unit=``/``energy_unit=`` when the header has none. Leading
  ``# key: value`` comment lines carry metadata (source, instrument, mjdref, timesys, ...).
* What :func:`write_events` writes (FITS or CSV), including MASK, WEIGHT and REALIZATION, and
  files it wrote before its FITS files carried the GADF keywords (TIME, ENERGY only).

:func:`write_events` writes FITS files as GADF DL3 ``EVENTS`` tables that
``gammapy.data.EventList.read`` and astropy's ``Table.read`` open (EVENT_ID, TIME, RA, DEC,
ENERGY with units; the mandatory GADF header keywords). What a list lacks (simulated events have
no sky directions, often no source position, epoch or run number) is written as a documented
placeholder, named in the header keyword ``BLFILLED`` and read back as absent, so every list
reads back bit for bit (:mod:`~bayeslag.events.gadf`). A list converts to and from an astropy
Table (:meth:`EventList.to_table`, :meth:`EventList.from_table`: TIME in s, ENERGY in TeV, any
time/energy unit converted on the way in) and a gammapy EventList (:meth:`EventList.to_gammapy`,
:meth:`EventList.from_gammapy`; gammapy is imported only there).

Bad input raises :class:`EventListError` naming the file, the column and what is wrong; nothing
is dropped unless asked (``on_bad='drop'``), and every drop or selection is counted in
``meta.notes``. Files are written atomically (a complete file or none) and damaged files are
refused: a CSV states its row count (``# num_rows: N``), so a truncated or edited copy is an
error, as are a cut gzip stream and a FITS file shorter than its headers promise.

Energy-unit sanity check (:class:`EnergyUnitWarning`): the median energy of a list is expected
between ``1e-5`` TeV (10 MeV, below the 20 MeV lower end of the Fermi-LAT band) and ``1e3`` TeV
(1 PeV, above the median of any gamma-ray instrument's events, LHAASO included). A median
outside that band almost always means a unit error, e.g. GeV or MeV values labelled TeV
(median ~1e3–1e6 "TeV") or TeV values labelled MeV (median ~1e-6 TeV). A mix-up of GeV and
TeV for GeV–TeV data stays inside the band and cannot be detected this way.

The submodules: :mod:`~bayeslag.events.errors` (:class:`EventListError`,
:class:`EnergyUnitWarning`), :mod:`~bayeslag.events.container` (:class:`EventMeta`,
:class:`EventList`, :class:`SelectionReport`), :mod:`~bayeslag.events.validation`
(:func:`validate`), :mod:`~bayeslag.events.units` (column units), :mod:`~bayeslag.events.gadf`
(what GADF columns and keywords mean, for files, Tables and gammapy alike),
:mod:`~bayeslag.events.interop` (the Table and gammapy conversions behind the methods),
:mod:`~bayeslag.events.fits` and :mod:`~bayeslag.events.csvio` (the FITS and CSV formats),
:mod:`~bayeslag.events.readwrite` (:func:`read_events`, :func:`read_dl3_runs`,
:func:`write_events`), :mod:`~bayeslag.events.selection` (selections by time, energy and
region) and :mod:`~bayeslag.events.summary` (:func:`summarize`, :func:`light_curve`). The
names below are the public ones; import them from ``bayeslag.events``.
"""

from bayeslag.events.container import (
    EnergyUnitWarning,
    EventList,
    EventListError,
    EventMeta,
    SelectionReport,
)
from bayeslag.events.fits import FERMI_MJDREF, HESS_DR1_ATTRIBUTION
from bayeslag.events.readwrite import read_dl3_runs, read_events, write_events
from bayeslag.events.selection import (
    Selection,
    SelectionError,
    angular_separation_deg,
    apply_selection,
    lat_psf_radius_deg,
    select_energy,
    select_on_region,
    select_psf_region,
    select_time,
)
from bayeslag.events.summary import light_curve, summarize
from bayeslag.events.validation import ENERGY_WARN_HIGH_TEV, ENERGY_WARN_LOW_TEV, validate

__all__ = [
    "ENERGY_WARN_HIGH_TEV",
    "ENERGY_WARN_LOW_TEV",
    "FERMI_MJDREF",
    "HESS_DR1_ATTRIBUTION",
    "EnergyUnitWarning",
    "EventList",
    "EventListError",
    "EventMeta",
    "Selection",
    "SelectionError",
    "SelectionReport",
    "angular_separation_deg",
    "apply_selection",
    "lat_psf_radius_deg",
    "light_curve",
    "read_dl3_runs",
    "read_events",
    "select_energy",
    "select_on_region",
    "select_psf_region",
    "select_time",
    "summarize",
    "validate",
    "write_events",
]
