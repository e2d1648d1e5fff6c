"""From an event list to a source card: selection, template, spectrum, background, card.

:func:`build_source` runs the steps on a list already read (:func:`read_source_events`):

1. :func:`~bayeslag.events.apply_selection` (time window relative to the reference time,
   energy range, ON region; times become relative to the reference);
2. :func:`~bayeslag.building.selection.split_bands`: the template-band and fit-band events
   (disjoint bands by default, so the template photons are not used again in the lag fit);
3. the background estimate in the ON selection of the fit band (reflected regions, annulus,
   off-pulse or none);
4. the emission-time template from the template-band times
   (:func:`bayeslag.building.build_template`);
5. the spectrum of the fit-band events (unbinned ML, mixed with the background spectrum at
   the estimated fraction);
6. the card: window = fit band × time window, ``num_events`` = fit-band ON events,
   ``e_ref`` = the mean energy of the template-band photons (the lag lever: the template is
   itself delayed by about Δt(⟨E⟩_template) for a linear (I = 1) lag; for I = 2 the exact
   lever would be ⟨E²⟩^½, which the card cannot know), the backgrounds, and a
   ``[provenance]`` table.

:func:`write_build` writes the card (TOML) and the fit-band events (CSV or FITS, with the card
name as their ``source``) atomically.
"""

from __future__ import annotations

import math
import os
import shlex
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from bayeslag._internal.jsonio import git_revision
from bayeslag.building.background import (
    BACKGROUND_METHODS,
    BackgroundEstimate,
    annulus_background,
    off_pulse_background,
    reflected_background,
)
from bayeslag.building.cardio import (
    card_dict,
    package_version,
    template_table,
    toml_plain,
    write_card,
)
from bayeslag.building.selection import (
    BuildError,
    SourceEvents,
    check_bands,
    split_bands,
)
from bayeslag.building.spectra import SPECTRUM_KINDS, SpectralFit, fit_spectrum
from bayeslag.events import (
    EventList,
    Selection,
    SelectionReport,
    apply_selection,
    write_events,
)
from bayeslag.sources.card import CARD_NAME
from bayeslag.sources.spectra import PowerLaw

__all__ = ["BuildConfig", "BuildResult", "build_source", "write_build"]

TemplateBuilder = Callable[..., tuple[Any, Mapping[str, Any]]]


@dataclass(frozen=True)
class BuildConfig:
    """What :func:`build_source` builds.

    Attributes
    ----------
    name : str
        Card name (a letter, then letters, digits, ``_``, ``-``, ``.``).
    redshift : float
    selection : Selection
        Must have a time window (the card's t_min, t_max).
    template_band, fit_band : (float, float) [TeV]
    template_kind : str
        Passed to ``build_template`` (``'kde'``, ``'blocks'``, ``'pulses'``).
    template_options : mapping
        Further keyword arguments of ``build_template``.
    spectrum : {'power_law', 'power_law_cutoff'}
    background : {'reflected', 'annulus', 'off-pulse', 'none'}
    annulus_deg : (float, float) [deg]
        Inner and outer annulus radius (``'annulus'``).
    off_pulse : (float, float) or None [s]
        Off-pulse interval relative to the reference (``'off-pulse'``).
    keep_template_band : bool
        Allow overlapping bands (the template photons then stay in the lag fit).
    seed : int
        Seed of ``build_template``.
    title, note : str
        Card title and note (a default note is written when empty).
    """

    name: str
    redshift: float
    selection: Selection
    template_band: tuple[float, float]
    fit_band: tuple[float, float]
    template_kind: str = "kde"
    template_options: Mapping[str, Any] = field(default_factory=dict)
    spectrum: str = "power_law"
    background: str = "none"
    annulus_deg: tuple[float, float] = (5.0, 10.0)
    off_pulse: tuple[float, float] | None = None
    keep_template_band: bool = False
    seed: int = 0
    title: str = ""
    note: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not CARD_NAME.match(self.name):
            raise BuildError(f"name: card name {self.name!r} must start with a letter and "
                             "contain only letters, digits, '_', '-' and '.'", field="name")
        if self.spectrum not in SPECTRUM_KINDS:
            raise BuildError(f"spectrum: unknown kind {self.spectrum!r}; expected one of "
                             f"{', '.join(SPECTRUM_KINDS)}", field="spectrum")
        if self.background not in BACKGROUND_METHODS:
            raise BuildError(f"background: unknown method {self.background!r}; expected one "
                             f"of {', '.join(BACKGROUND_METHODS)}", field="background")
        if self.background == "off-pulse" and self.off_pulse is None:
            raise BuildError("background 'off-pulse' needs an off-pulse interval (off_pulse)",
                             field="off_pulse")
        if self.selection.t_window is None:
            raise BuildError("a time window is needed: it is the card's [t_min, t_max]",
                             field="t_window")
        if not (isinstance(self.redshift, int | float) and math.isfinite(self.redshift)
                and self.redshift >= 0):
            raise BuildError(f"redshift: expected a finite number >= 0, got "
                             f"{self.redshift!r}", field="redshift")
        tb, fb = check_bands(self.template_band, self.fit_band, self.keep_template_band)
        object.__setattr__(self, "template_band", tb)
        object.__setattr__(self, "fit_band", fb)


class BuildResult(NamedTuple):
    """What :func:`build_source` made (nothing is written yet; see :func:`write_build`).

    Attributes
    ----------
    card : dict
        The card, ready for :func:`~bayeslag.building.cardio.card_toml`.
    fit_events : EventList
        The fit-band ON events, times relative to the reference, ``meta.source`` = card name.
    num_template_events : int
    template : NamedTuple
    template_info : dict
    template_kind : str
        The kind asked of the template builder (the card's kind may differ, e.g.
        ``smoothed_blocks`` for ``blocks``).
    spectrum : SpectralFit
    background : BackgroundEstimate or None
    e_ref : float [TeV]
    reports : tuple of SelectionReport
        The selection steps, then the template-band and fit-band cuts.
    timings : dict
        Seconds per step.
    """

    card: dict[str, Any]
    fit_events: EventList
    num_template_events: int
    template: Any
    template_info: dict[str, Any]
    template_kind: str
    spectrum: SpectralFit
    background: BackgroundEstimate | None
    e_ref: float
    reports: tuple[SelectionReport, ...]
    timings: dict[str, float]

    def summary(self) -> dict[str, Any]:
        """The numbers a caller prints: counts, fitted values, background, e_ref."""
        bg = self.background
        return {
            "name": self.card["name"],
            "redshift": self.card["redshift"],
            "num_template_events": self.num_template_events,
            "num_fit_events": self.fit_events.num_events,
            "template_kind": self.template_kind,
            "card_template_kind": self.card["signal"]["template"]["kind"],
            "spectral_kind": self.spectrum.kind,
            "spectral_index": self.spectrum.index,
            "spectral_index_err": _finite(self.spectrum.index_err),
            "e_cut_tev": self.spectrum.e_cut,
            "background_method": "none" if bg is None else bg.method,
            "background_counts": 0.0 if bg is None else bg.expected,
            "background_counts_err": 0.0 if bg is None else bg.expected_err,
            "background_fraction": 0.0 if bg is None else bg.fraction,
            "background_fraction_err": 0.0 if bg is None else bg.fraction_err,
            "background_index": None if bg is None or bg.spectrum is None
            else bg.spectrum.index,
            "e_ref_tev": self.e_ref,
            "window": dict(self.card["window"]),
            "selection_steps": [_report_dict(r) for r in self.reports],
        }


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _report_dict(report: SelectionReport) -> dict[str, Any]:
    return {"selection": report.selection, "criterion": report.criterion,
            "num_before": report.num_before, "num_kept": report.num_kept,
            "num_dropped": report.num_dropped}


def _default_template_builder() -> TemplateBuilder:
    from bayeslag.building.templates import build_template  # the other helper's module

    return build_template


def _accepts(func: Callable[..., Any], name: str) -> bool:
    """Whether ``func`` takes a keyword argument ``name`` (or ``**kwargs``)."""
    import inspect

    try:
        params = inspect.signature(func).parameters
    except (TypeError, ValueError):  # pragma: no cover - builtins
        return False
    return name in params or any(p.kind is inspect.Parameter.VAR_KEYWORD
                                 for p in params.values())


def _check_template_options(builder: Callable[..., Any], options: Mapping[str, Any]) -> None:
    """Refuse template options the builder does not take (before any work is done)."""
    import inspect

    try:
        params = inspect.signature(builder).parameters
    except (TypeError, ValueError):  # pragma: no cover - builtins
        return
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    known = [n for n, p in params.items() if p.kind is inspect.Parameter.KEYWORD_ONLY]
    unknown = [k for k in options if k not in known]
    if unknown:
        raise BuildError(f"template option(s) {', '.join(unknown)}: not options of the "
                         f"template builder; known: {', '.join(known)}",
                         field="template_options")


def build_source(source: SourceEvents | EventList, config: BuildConfig, *,
                 template_builder: TemplateBuilder | None = None,
                 command: Sequence[str] | None = None, provenance: bool = True
                 ) -> BuildResult:
    """Build a source card from the events of one source (see module doc).

    Parameters
    ----------
    source : SourceEvents or EventList
        From :func:`~bayeslag.building.selection.read_source_events` (DL3 runs carry their
        paths, needed by the reflected-region background), or a list.
    config : BuildConfig
    template_builder : callable, optional
        ``f(times, kind, t_min, t_max, **options) -> (template, info)`` (``seed`` is passed
        when it takes one); default :func:`bayeslag.building.build_template`.
    command : sequence of str, optional
        The command line, for the provenance table.
    provenance : bool
        Whether the card gets a ``[provenance]`` table.

    Returns
    -------
    BuildResult

    Raises
    ------
    BuildError, SelectionError
        One line naming the argument at fault and the numbers.
    """
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    _check_template_options(template_builder or _default_template_builder(),
                            config.template_options)
    if isinstance(source, EventList):
        source = SourceEvents(source, (), False)
    events = source.events
    sel = config.selection
    selected, sel_reports = apply_selection(events, sel)
    tmpl_events, fit_events, band_reports = split_bands(selected, config.template_band,
                                                         config.fit_band)
    timings["selection_s"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    num_on = fit_events.num_events
    background: BackgroundEstimate | None = None
    if config.background == "reflected":
        if not source.dl3 or not source.paths:
            raise BuildError("background 'reflected' needs DL3 runs with a pointing position "
                             "(RA_PNT/DEC_PNT); use 'annulus', 'off-pulse' or 'none'",
                             field="background")
        background = reflected_background(source.paths, sel, config.fit_band)
        if background.num_on != num_on:  # the per-run count must equal the combined one
            raise BuildError(f"background: {background.num_on} ON events counted run by run, "
                             f"{num_on} in the combined selection", field="background")
    elif config.background == "annulus":
        background = annulus_background(events, sel, config.fit_band, num_on,
                                        inner_deg=config.annulus_deg[0],
                                        outer_deg=config.annulus_deg[1])
    elif config.background == "off-pulse":
        assert config.off_pulse is not None
        background = off_pulse_background(events, sel, config.fit_band, num_on,
                                          config.off_pulse)
    if background is not None and background.fraction >= 1.0:
        raise BuildError(f"background: {background.expected:.4g} ± "
                         f"{background.expected_err:.3g} expected background events, not "
                         f"fewer than the {num_on} ON events of the fit band",
                         field="background")
    timings["background_s"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    builder = template_builder or _default_template_builder()
    t_min, t_max = sel.t_window  # type: ignore[misc]
    options = dict(config.template_options)
    if _accepts(builder, "seed"):
        options.setdefault("seed", config.seed)
    template, info = builder(np.asarray(tmpl_events.time), config.template_kind, t_min, t_max,
                             **options)
    info = dict(info)
    timings["template_s"] = time.perf_counter() - t2

    t3 = time.perf_counter()
    e_lo, e_hi = config.fit_band
    bg_spec = None
    bg_fraction = 0.0
    if background is not None and background.spectrum is not None and background.fraction > 0:
        bg_spec = PowerLaw(background.spectrum.index, e_lo, e_hi)
        bg_fraction = background.fraction
    spectrum = fit_spectrum(fit_events.energy, e_lo, e_hi, config.spectrum,
                            background=bg_spec, background_fraction=bg_fraction)
    timings["spectrum_s"] = time.perf_counter() - t3

    e_ref = float(np.mean(tmpl_events.energy))
    if not e_ref < e_hi:
        raise BuildError(f"template_band: the mean template energy e_ref = {e_ref!r} TeV is "
                         f"not below the fit band's upper end {e_hi!r} TeV (the card needs "
                         "e_ref < e_max); use a template band below the fit band",
                         field="template_band")

    spec_table: dict[str, Any] = {"kind": spectrum.kind, "index": spectrum.index}
    if spectrum.e_cut is not None:
        spec_table["e_cut"] = spectrum.e_cut
    backgrounds = []
    if bg_spec is not None:
        backgrounds.append({"name": {"reflected": "reflected_regions", "annulus":
                                     "off_source_annulus", "off-pulse": "off_pulse"}[
                                         background.method],  # type: ignore[union-attr]
                            "fraction": bg_fraction,
                            "spectrum": {"kind": "power_law", "index": bg_spec.index}})
    meta = fit_events.meta
    excluded = ("excluded from the lag fit (disjoint bands)" if not config.keep_template_band
                else "kept in the lag fit (keep_template_band)")
    note = config.note or (
        f"Built by bayeslag source build from {meta.origin or 'an event list'}: "
        f"{num_on} ON events in {e_lo:g}-{e_hi:g} TeV and {t_min:g}-{t_max:g} s after the "
        f"reference time; {config.template_kind} template from {tmpl_events.num_events} "
        f"events in {config.template_band[0]:g}-{config.template_band[1]:g} TeV, {excluded}; "
        f"e_ref = mean template energy; {spectrum.kind} index {spectrum.index:.3f}; "
        + ("no background estimate." if background is None else
           f"{background.method} background fraction {background.fraction:.3g} ± "
           f"{background.fraction_err:.2g}."))
    prov = None
    if provenance:
        offset = sel.reference_offset(events)
        prov = toml_plain({
            "command": shlex.join(["bayeslag", *(command if command is not None
                                                else sys.argv[1:])]),
            "bayeslag_version": package_version(),
            "git_revision": git_revision(),
            "events": {"origin": events.meta.origin, "paths": [str(p) for p in source.paths],
                       "num_read": len(events), "instrument": events.meta.instrument,
                       "reference_s_in_file_frame": offset,
                       "timeref_s": meta.timeref_s},
            "selection": sel.to_dict(),
            "steps": [_report_dict(r) for r in (*sel_reports, *band_reports)],
            "bands": {"template_band_tev": list(config.template_band),
                      "fit_band_tev": list(config.fit_band),
                      "template_photons_in_fit": config.keep_template_band},
            "template": {"kind": config.template_kind, "options": dict(config.template_options),
                         "seed": config.seed, "num_events": tmpl_events.num_events,
                         "info": info},
            "spectrum": spectrum.to_dict(),
            "background": {"method": config.background} if background is None
            else background.to_dict(),
            "e_ref": {"value_tev": e_ref, "rule": "mean energy of the template-band photons"},
        })
    card = card_dict(name=config.name, redshift=float(config.redshift), num_events=num_on,
                     window={"t_min": t_min, "t_max": t_max, "e_min": e_lo, "e_max": e_hi},
                     template=template_table(template, info), spectrum=spec_table,
                     backgrounds=backgrounds, e_ref=e_ref, title=config.title or config.name,
                     instrument=meta.instrument, note=note, approximate=False,
                     provenance=prov)
    fit_out = replace(fit_events, meta=replace(meta, source=config.name))
    timings["total_s"] = time.perf_counter() - t0
    return BuildResult(card=card, fit_events=fit_out,
                       num_template_events=tmpl_events.num_events, template=template,
                       template_info=info, template_kind=config.template_kind,
                       spectrum=spectrum, background=background,
                       e_ref=e_ref, reports=(*sel_reports, *band_reports), timings=timings)


def write_build(result: BuildResult, card_path: str | os.PathLike[str],
                events_path: str | os.PathLike[str] | None = None, *,
                overwrite: bool = False) -> list[Path]:
    """Write the card and (optionally) the fit-band events, each atomically.

    Both paths are checked before either is written.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    FileExistsError
        A path exists and ``overwrite`` is False.
    """
    paths = [Path(card_path)] + ([Path(events_path)] if events_path is not None else [])
    if len(paths) == 2 and paths[0].resolve() == paths[1].resolve():
        raise BuildError(f"the card and the events would both be written to {paths[0]}",
                         field="events_out")
    for p in paths:
        if (p.exists() or p.is_symlink()) and not overwrite:
            raise FileExistsError(f"{p} exists; pass overwrite=True to replace it")
    written = [write_card(result.card, paths[0], overwrite=overwrite)]
    if events_path is not None:
        written.append(write_events(result.fit_events, paths[1], overwrite=overwrite))
    return written
