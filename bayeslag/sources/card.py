"""Source cards on disk: TOML parsing and validation, built-in lookup and loading.

:func:`load` takes a built-in name (case-insensitive) or a path and returns the parsed,
validated and cached :class:`~bayeslag.sources.model.SourceCard`; :func:`load_file` parses
any file, :func:`available` lists the built-in cards (``models/sources``), and
:func:`source_model` goes straight to the pytree. A malformed card raises :class:`CardError`
naming the file and the key. ``load_source``, ``load_source_file`` and ``available_sources``
are the same functions under their older names.

Bounds (checked when a card is read, before anything is compiled; each violation names the
file and the key):

* ``redshift`` in [0, 20] (:data:`REDSHIFT_RANGE`): where κ_* is validated
  (:data:`bayeslag.physics.Z_MAX`), beyond the farthest γ-ray source (z ≈ 9.4);
* ``num_events`` in [1, 10^8] (:data:`MAX_EVENTS`): ~3e4 × the largest built-in card; one
  realisation of 10^8 events already takes ~2 GB;
* window times finite with |t| ≤ 1e12 s (:data:`TIME_MAX`, ~30 000 years: MET, Unix and MJD
  seconds fit), t_min < t_max, and the window wider than 1e-9 of |t| (float64 resolves it);
* window energies in [1e-9, 1e6] TeV (:data:`ENERGY_RANGE`, 1 keV to 1 EeV), e_min < e_max;
  ``e_ref`` in [0, e_max) (e_ref = e_max would make the lag lever E_max^I − E_ref^I zero);
* spectral and decay indices in [-10, 10] (:data:`INDEX_RANGE`): observed photon indices lie
  between about 1 and 5; |index| ≤ 10 keeps E^−index and its normalisation inside float64
  over the widest energy window (15 decades);
* ``e_cut`` ≥ 0.1 e_min (the range where the cutoff normalisation is validated to 1e-13), and
  the cutoff must keep at least 1e-3 of the power law's events (:data:`MIN_ACCEPTANCE`: the
  exact sampler draws by rejection);
* pulse centres (``means``, ``peaks``) inside [t_min, t_max]; pulse widths in
  [1e-6, 1e3] × (t_max − t_min) (:data:`WIDTH_RANGE`: narrower is a δ spike no instrument
  resolves, wider is flat); amplitudes and table heights ≤ 1e30 (:data:`AMPLITUDE_MAX`, with
  amplitudes ≥ 1e-30); at most 1000 pulses (:data:`MAX_PULSES`) and 10^5 table bins
  (:data:`MAX_BINS`);
* ``smoothed_blocks`` templates: edges and heights as for ``tabulated`` (at most 10^5 blocks,
  heights non-negative with one positive, the blocks overlapping the window), ``smoothing`` in
  [1e-6, 1e3] × (t_max − t_min) like a pulse width;
* ``t_start`` of a power-law decay in [1e-6 s, t_max) (:data:`T_START_MIN`: t^−index stays
  below 1e60);
* background fractions in [0, 1) with sum < 1, at most 16 backgrounds
  (:data:`MAX_BACKGROUNDS`);
* pulsar cards (``distance_kpc`` instead of ``redshift``, issue 17): ``distance_kpc`` in
  [1e-3, 100] kpc, a ``[pulsar]`` table (ephemeris, phase window, off-pulse interval) and a
  ``phase_gaussians`` template, ``[window]`` with energies only; checked by
  :func:`bayeslag.sources.pulsar.parse_pulsar` (the window becomes [φ_min, φ_max]/ν in pulse
  time, ``redshift`` z_eff = H0 d/c at H0 = 73);
* the optional ``[provenance]`` table (how the card was built: command, selection, fitted
  values with uncertainties) is free-form: nested tables and arrays of strings, integers,
  finite floats and booleans (no dates), at most :data:`MAX_PROVENANCE_CHARS` characters as
  JSON; it is kept as text on :attr:`SourceCard.provenance` and never evaluated.
"""

from __future__ import annotations

import functools
import itertools
import json
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from bayeslag._internal import registry
from bayeslag._internal.toml import (
    CardError,
    as_float,
    check_keys,
    check_length,
    check_range,
    get_float,
    get_int,
    get_references,
    get_str,
    read_toml,
)
from bayeslag.physics import Z_MAX
from bayeslag.sources.model import SourceCard, SourceModel
from bayeslag.sources.pulsar import parse_pulsar, pulsar_redshift
from bayeslag.sources.spectra import PowerLaw, PowerLawCutoff, cutoff_acceptance
from bayeslag.sources.templates import (
    AsymmetricGaussianPulses,
    GaussianPulses,
    PowerLawDecay,
    SmoothedBlocks,
    Tabulated,
)

__all__ = [
    "AMPLITUDE_MAX",
    "CARD_NAME",
    "ENERGY_RANGE",
    "INDEX_RANGE",
    "MAX_BACKGROUNDS",
    "MAX_BINS",
    "MAX_EVENTS",
    "MAX_PROVENANCE_CHARS",
    "MAX_PULSES",
    "MIN_ACCEPTANCE",
    "REDSHIFT_RANGE",
    "REPLACEABLE_TABLES",
    "TIME_MAX",
    "T_START_MIN",
    "WIDTH_RANGE",
    "CardError",
    "available",
    "available_sources",
    "load",
    "load_file",
    "load_source",
    "load_source_file",
    "load_with_tables",
    "source_model",
]

#: Allowed source redshifts (inclusive): where κ_* is validated (physics.Z_MAX).
REDSHIFT_RANGE = (0.0, Z_MAX)
#: Most events a card may give (``num_events``).
MAX_EVENTS = 10**8
#: Largest |t| [s] of a window or template time.
TIME_MAX = 1e12
#: Allowed window energies [TeV] (inclusive): 1 keV to 1 EeV.
ENERGY_RANGE = (1e-9, 1e6)
#: Allowed spectral and decay indices (inclusive).
INDEX_RANGE = (-10.0, 10.0)
#: Smallest fraction of a power law's events a cutoff may keep (rejection sampling).
MIN_ACCEPTANCE = 1e-3
#: Allowed pulse widths as multiples of the window duration t_max − t_min (inclusive).
WIDTH_RANGE = (1e-6, 1e3)
#: Largest template amplitude or table height (amplitudes are also >= 1/AMPLITUDE_MAX).
AMPLITUDE_MAX = 1e30
#: Most pulses of a template.
MAX_PULSES = 1000
#: Most bins of a tabulated template.
MAX_BINS = 100_000
#: Earliest start [s] of a power-law decay.
T_START_MIN = 1e-6
#: Most background components.
MAX_BACKGROUNDS = 16
#: Longest ``[provenance]`` table, in characters of its JSON text.
MAX_PROVENANCE_CHARS = 1_000_000
_CUTOFF_MIN = 0.1  # e_cut >= _CUTOFF_MIN × e_min

#: What a card name may be: a letter, then letters, digits, ``_``, ``-``, ``.``.
CARD_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_\-.]*$")
_TOP_KEYS = {"name", "title", "instrument", "redshift", "num_events", "e_ref", "approximate",
             "note", "references", "aliases", "window", "signal", "backgrounds",
             "provenance", "class", "distance_kpc", "pulsar"}
#: Source classes a card's ``class`` may name (the populations of the hierarchical
#: intrinsic-lag model; same list as :data:`bayeslag.priors.SOURCE_CLASSES`).
SOURCE_CLASSES = ("agn_flare", "grb", "pulsar")
_TOP_REQUIRED = {"name", "num_events", "window", "signal"}  # and redshift or distance_kpc
_WINDOW_KEYS = {"t_min", "t_max", "e_min", "e_max"}
_SIGNAL_KEYS = {"template", "spectrum"}
_BACKGROUND_KEYS = {"name", "fraction", "spectrum"}

_TEMPLATE_KEYS: dict[str, tuple[str, ...]] = {
    "gaussians": ("means", "sigmas", "amplitudes"),
    "asymmetric_gaussians": ("peaks", "sigma_rise", "sigma_decay", "amplitudes"),
    "power_law_decay": ("index", "t_start"),
    "tabulated": ("edges", "heights"),
    "smoothed_blocks": ("edges", "heights", "smoothing"),
}
_SPECTRUM_KEYS: dict[str, tuple[str, ...]] = {
    "power_law": ("index",),
    "power_law_cutoff": ("index", "e_cut"),
}


def _get_table(path: Path, table: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    if key not in table:
        raise CardError(path, f"{where}{key}", "missing required table")
    value = table[key]
    if not isinstance(value, dict):
        raise CardError(path, f"{where}{key}", f"expected a table [{where}{key}], got "
                        f"{type(value).__name__}")
    return value


def _get_float_list(path: Path, table: dict[str, Any], key: str, where: str,
                    maximum: int = MAX_PULSES) -> tuple[float, ...]:
    value = table[key]
    if not isinstance(value, list) or not value:
        raise CardError(path, f"{where}{key}", "expected a non-empty array of numbers, got "
                        f"{type(value).__name__} {_short(value)}")
    check_length(path, f"{where}{key}", value, maximum, "values")
    return tuple(as_float(path, v, f"{where}{key}[{i}]") for i, v in enumerate(value))


def _require_positive(path: Path, values: tuple[float, ...] | float, key: str,
                      what: str = "positive") -> None:
    vals = values if isinstance(values, tuple) else (values,)
    for i, v in enumerate(vals):
        if not v > 0.0:
            suffix = f"[{i}]" if isinstance(values, tuple) else ""
            raise CardError(path, f"{key}{suffix}", f"expected a {what} number, got {v!r}")


def _short(value: Any, width: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= width else text[: width - 1] + "…"


def _check_each(path: Path, values: tuple[float, ...], key: str, low: float, high: float,
                why: str) -> None:
    for i, v in enumerate(values):
        check_range(path, f"{key}[{i}]", v, low, high, why)


def _get_kind(path: Path, table: dict[str, Any], where: str, kinds: dict[str, Any]) -> str:
    kind = get_str(path, table, "kind", where, code_check=True)
    if kind not in kinds:
        raise CardError(path, f"{where}kind", f"unknown kind {kind!r}; expected one of "
                        f"{', '.join(kinds)}")
    return kind


def _parse_table(path: Path, table: dict[str, Any], where: str, t_min: float,
                 t_max: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Edges and heights of a ``tabulated`` or ``smoothed_blocks`` template, validated."""
    edges = _get_float_list(path, table, "edges", where, MAX_BINS + 1)
    heights = _get_float_list(path, table, "heights", where, MAX_BINS + 1)
    if len(edges) != len(heights) + 1:
        raise CardError(path, f"{where}heights", f"expected len(edges) − 1 = "
                        f"{len(edges) - 1} heights, got {len(heights)}")
    if any(b <= a for a, b in itertools.pairwise(edges)):
        raise CardError(path, f"{where}edges", "expected strictly increasing edges")
    if any(h < 0 for h in heights) or not any(h > 0 for h in heights):
        raise CardError(path, f"{where}heights", "expected non-negative heights, "
                        "at least one positive")
    _check_each(path, edges, f"{where}edges", -TIME_MAX, TIME_MAX,
                f"times are limited to ±{TIME_MAX:g} s")
    _check_each(path, heights, f"{where}heights", 0.0, AMPLITUDE_MAX,
                "heights are relative; keep them within float64 when multiplied by "
                "bin widths")
    if edges[0] >= t_max or edges[-1] <= t_min:
        raise CardError(path, f"{where}edges", f"the table [{edges[0]}, {edges[-1]}] s "
                        f"does not overlap the window [{t_min}, {t_max}] s")
    return edges, heights


def _provenance_value(path: Path, value: Any, key: str) -> Any:
    """``value`` checked to be strings, ints, finite floats, bools, lists and tables only."""
    if isinstance(value, dict):
        return {str(k): _provenance_value(path, v, f"{key}.{k}") for k, v in value.items()}
    if isinstance(value, list):
        return [_provenance_value(path, v, f"{key}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, float) and not math.isfinite(value):
        raise CardError(path, key, f"expected a finite number, got {value!r}")
    if isinstance(value, str | bool | int | float):
        return value
    raise CardError(path, key, f"expected a string, number, boolean, array or table, got "
                    f"{type(value).__name__} {_short(value)}")


def _parse_provenance(path: Path, data: dict[str, Any]) -> str:
    """The ``[provenance]`` table as canonical JSON text ("" when absent)."""
    if "provenance" not in data:
        return ""
    raw = data["provenance"]
    if not isinstance(raw, dict):
        raise CardError(path, "provenance", f"expected a table [provenance], got "
                        f"{type(raw).__name__} {_short(raw)}")
    # depth is bounded by read_toml (MAX_DEPTH levels), so this recursion is too
    text = json.dumps(_provenance_value(path, raw, "provenance"), sort_keys=True,
                      ensure_ascii=False, separators=(",", ":"))
    if len(text) > MAX_PROVENANCE_CHARS:
        raise CardError(path, "provenance", f"the table holds {len(text)} characters as JSON, "
                        f"more than {MAX_PROVENANCE_CHARS}: keep provenance to what rebuilds "
                        "the card")
    return text


def _parse_template(path: Path, table: dict[str, Any], t_min: float, t_max: float) -> Any:
    where = "signal.template."
    kind = _get_kind(path, table, where, _TEMPLATE_KEYS)
    keys = _TEMPLATE_KEYS[kind]
    check_keys(path, table, where, {"kind", *keys}, {"kind", *keys})
    if kind == "power_law_decay":
        index = _get_index(path, table, where)
        t_start = get_float(path, table, "t_start", where)
        _require_positive(path, t_start, f"{where}t_start")
        if t_start >= t_max:
            raise CardError(path, f"{where}t_start", f"the emission starts at {t_start} s, "
                            f"after the window ends (t_max = {t_max} s)")
        check_range(path, f"{where}t_start", t_start, T_START_MIN, t_max,
                    f"a decay t^-index starting earlier than {T_START_MIN:g} s after the "
                    "trigger is not resolved by any instrument", closed=(True, False))
        return PowerLawDecay(index=index, t_start=t_start)
    if kind in ("tabulated", "smoothed_blocks"):
        edges, heights = _parse_table(path, table, where, t_min, t_max)
        if kind == "tabulated":
            return Tabulated(edges=edges, heights=heights)
        smoothing = get_float(path, table, "smoothing", where)
        _require_positive(path, smoothing, f"{where}smoothing")
        duration = t_max - t_min
        check_range(path, f"{where}smoothing", smoothing, WIDTH_RANGE[0] * duration,
                    WIDTH_RANGE[1] * duration, f"the smoothing width must lie within "
                    f"[{WIDTH_RANGE[0]:g}, {WIDTH_RANGE[1]:g}] × the window duration "
                    f"{duration:g} s (narrower is a step no instrument resolves, wider is "
                    "flat)")
        return SmoothedBlocks(edges=edges, heights=heights, smoothing=smoothing)
    lists = {k: _get_float_list(path, table, k, where, MAX_PULSES) for k in keys}
    lengths = {k: len(v) for k, v in lists.items()}
    if len(set(lengths.values())) != 1:
        first = keys[0]
        for k in keys[1:]:
            if lengths[k] != lengths[first]:
                raise CardError(path, f"{where}{k}", f"expected {lengths[first]} values (as "
                                f"many as {first}), got {lengths[k]}")
    for k in keys[1:]:  # widths and amplitudes
        _require_positive(path, lists[k], f"{where}{k}")
    centre = keys[0]
    _check_each(path, lists[centre], f"{where}{centre}", t_min, t_max,
                "a pulse must peak inside the observation window [t_min, t_max]")
    duration = t_max - t_min
    for k in keys[1:-1]:
        _check_each(path, lists[k], f"{where}{k}", WIDTH_RANGE[0] * duration,
                    WIDTH_RANGE[1] * duration, f"pulse widths must lie within "
                    f"[{WIDTH_RANGE[0]:g}, {WIDTH_RANGE[1]:g}] × the window duration "
                    f"{duration:g} s (narrower is a δ spike, wider is flat)")
    _check_each(path, lists["amplitudes"], f"{where}amplitudes", 1.0 / AMPLITUDE_MAX,
                AMPLITUDE_MAX, "amplitudes are relative peak heights")
    if kind == "gaussians":
        return GaussianPulses(means=lists["means"], sigmas=lists["sigmas"],
                              amplitudes=lists["amplitudes"])
    return AsymmetricGaussianPulses(peaks=lists["peaks"], sigma_rise=lists["sigma_rise"],
                                    sigma_decay=lists["sigma_decay"],
                                    amplitudes=lists["amplitudes"])


def _parse_spectrum(path: Path, table: dict[str, Any], where: str, e_min: float,
                    e_max: float) -> Any:
    kind = _get_kind(path, table, where, _SPECTRUM_KEYS)
    keys = _SPECTRUM_KEYS[kind]
    check_keys(path, table, where, {"kind", *keys}, {"kind", *keys})
    index = _get_index(path, table, where)
    if kind == "power_law":
        return PowerLaw(index=index, e_min=e_min, e_max=e_max)
    e_cut = get_float(path, table, "e_cut", where)
    _require_positive(path, e_cut, f"{where}e_cut")
    check_range(path, f"{where}e_cut", e_cut, _CUTOFF_MIN * e_min, math.inf,
                f"a cutoff below {_CUTOFF_MIN:g} × e_min = {_CUTOFF_MIN * e_min:g} TeV leaves "
                "no events in the window (and is outside the validated normalisation)")
    kept = cutoff_acceptance(index, e_cut, e_min, e_max)
    if not kept >= MIN_ACCEPTANCE:
        raise CardError(path, f"{where}e_cut", f"{e_cut!r} keeps only {kept:.3g} of the "
                        f"power law's events in the window (at least {MIN_ACCEPTANCE:g} "
                        "needed: events are drawn by rejection); raise e_cut or the index")
    return PowerLawCutoff(index=index, e_cut=e_cut, e_min=e_min, e_max=e_max)


def _get_index(path: Path, table: dict[str, Any], where: str) -> float:
    lo, hi = INDEX_RANGE
    return check_range(path, f"{where}index", get_float(path, table, "index", where), lo, hi,
                       f"observed photon and decay indices lie between about 1 and 5; "
                       f"|index| <= {hi:g} keeps E^-index inside float64 over any allowed "
                       "window")


def _parse_source(path: Path, data: dict[str, Any]) -> SourceCard:
    check_keys(path, data, "", _TOP_KEYS, _TOP_REQUIRED)
    name = get_str(path, data, "name")
    if not CARD_NAME.match(name):
        raise CardError(path, "name", f"card name {name!r} must start with a letter and "
                        "contain only letters, digits, '_', '-' and '.'")
    is_pulsar = "distance_kpc" in data or "pulsar" in data
    if is_pulsar and "redshift" in data:
        raise CardError(path, "redshift", "a pulsar card gives distance_kpc, not a redshift "
                        "(its z_eff = H0 d/c is derived)")
    if is_pulsar and "distance_kpc" not in data:
        raise CardError(path, "distance_kpc", "a card with a [pulsar] table needs distance_kpc")
    redshift = 0.0 if is_pulsar else get_float(path, data, "redshift")
    if redshift < 0.0:
        raise CardError(path, "redshift", f"expected a redshift >= 0, got {redshift}")
    check_range(path, "redshift", redshift, *REDSHIFT_RANGE,
                f"κ_* is validated up to z = {Z_MAX:g}, beyond the farthest γ-ray source "
                "(z ≈ 9.4)")
    num_events = get_int(path, data, "num_events")
    if num_events < 1:
        raise CardError(path, "num_events", f"expected a positive integer, got {num_events}")
    if num_events > MAX_EVENTS:
        raise CardError(path, "num_events", f"{num_events} is outside [1, {MAX_EVENTS:.0e}]: "
                        "no single-source data set is that large, and one realisation of "
                        f"{MAX_EVENTS:.0e} events already takes ~2 GB")
    e_ref = get_float(path, data, "e_ref", default=0.0)
    if e_ref < 0.0:
        raise CardError(path, "e_ref", f"expected a reference energy >= 0 TeV, got {e_ref}")
    approximate = data.get("approximate", False)
    if not isinstance(approximate, bool):
        raise CardError(path, "approximate", f"expected true or false, got {approximate!r}")

    window = _get_table(path, data, "window", "")
    pulsar = None
    if is_pulsar:  # the window in time is the phase window in pulse time φ/ν
        check_keys(path, window, "window.", {"e_min", "e_max"}, {"e_min", "e_max"})
        signal = _get_table(path, data, "signal", "")
        pulsar = parse_pulsar(path, data, signal.get("template"))
        redshift = pulsar_redshift(pulsar.distance_kpc)
        window = {**window, "t_min": pulsar.phase_min / pulsar.frequency,
                  "t_max": pulsar.phase_max / pulsar.frequency}
    check_keys(path, window, "window.", _WINDOW_KEYS, _WINDOW_KEYS)
    t_min, t_max, e_min, e_max = (get_float(path, window, k, "window.")
                                  for k in ("t_min", "t_max", "e_min", "e_max"))
    for key, value in (("t_min", t_min), ("t_max", t_max)):
        check_range(path, f"window.{key}", value, -TIME_MAX, TIME_MAX,
                    f"times are limited to ±{TIME_MAX:g} s (~30 000 years)")
    if t_min >= t_max:
        raise CardError(path, "window.t_max", f"expected t_max > t_min, got t_min = {t_min} s, "
                        f"t_max = {t_max} s")
    if t_max - t_min <= 1e-9 * max(abs(t_min), abs(t_max)):
        raise CardError(path, "window.t_max", f"the window [{t_min!r}, {t_max!r}] s is "
                        "narrower than 1e-9 of its times: float64 cannot resolve events in it "
                        "(give times relative to a reference time)")
    _require_positive(path, e_min, "window.e_min")
    for key, value in (("e_min", e_min), ("e_max", e_max)):
        check_range(path, f"window.{key}", value, *ENERGY_RANGE,
                    "energies in TeV from 1 keV to 1 EeV")
    if e_min >= e_max:
        raise CardError(path, "window.e_max", f"expected e_max > e_min, got e_min = {e_min} "
                        f"TeV, e_max = {e_max} TeV")
    if e_ref >= e_max:
        raise CardError(path, "e_ref", f"{e_ref!r} is outside [0, e_max = {e_max:g}) TeV: the "
                        "lag lever E_max^I − E_ref^I that sets the lag scale must be positive")

    signal = _get_table(path, data, "signal", "")
    check_keys(path, signal, "signal.", _SIGNAL_KEYS, _SIGNAL_KEYS)
    template = (pulsar.template() if pulsar is not None else
                _parse_template(path, _get_table(path, signal, "template", "signal."),
                                t_min, t_max))
    spectrum = _parse_spectrum(path, _get_table(path, signal, "spectrum", "signal."),
                               "signal.spectrum.", e_min, e_max)

    raw_bgs = data.get("backgrounds", [])
    if not isinstance(raw_bgs, list):
        raise CardError(path, "backgrounds", "expected an array of tables [[backgrounds]]")
    check_length(path, "backgrounds", raw_bgs, MAX_BACKGROUNDS, "[[backgrounds]]")
    backgrounds: list[tuple[str, float, Any]] = []
    for i, raw in enumerate(raw_bgs):
        where = f"backgrounds[{i}]."
        if not isinstance(raw, dict):
            raise CardError(path, f"backgrounds[{i}]", "expected a table with keys name, "
                            "fraction and [spectrum]")
        check_keys(path, raw, where, _BACKGROUND_KEYS, _BACKGROUND_KEYS)
        bg_name = get_str(path, raw, "name", where, code_check=True)
        if bg_name in (b[0] for b in backgrounds):
            raise CardError(path, f"{where}name", f"duplicate background name {bg_name!r}")
        fraction = get_float(path, raw, "fraction", where)
        if not 0.0 <= fraction < 1.0:
            raise CardError(path, f"{where}fraction", f"expected a fraction in [0, 1), got "
                            f"{fraction}")
        bg_spec = _parse_spectrum(path, _get_table(path, raw, "spectrum", where),
                                  f"{where}spectrum.", e_min, e_max)
        backgrounds.append((bg_name, fraction, bg_spec))
    total = sum(b[1] for b in backgrounds)
    if total >= 1.0:
        raise CardError(path, "backgrounds", f"background fractions sum to {total:g} >= 1; "
                        "the signal fraction 1 − Σ fractions must be positive")

    aliases = data.get("aliases", [])
    if not isinstance(aliases, list) or not all(isinstance(a, str) for a in aliases):
        raise CardError(path, "aliases", "expected a list of strings")
    source_class = data.get("class", "")
    if source_class != "" and source_class not in SOURCE_CLASSES:
        raise CardError(path, "class", f"expected one of {', '.join(SOURCE_CLASSES)}, got "
                        f"{source_class!r}")
    return SourceCard(
        name=name,
        title=get_str(path, data, "title", default=name),
        instrument=get_str(path, data, "instrument", default="", code_check=True),
        redshift=redshift,
        t_min=t_min, t_max=t_max, e_min=e_min, e_max=e_max,
        num_events=num_events,
        e_ref=e_ref,
        template=template,
        spectrum=spectrum,
        backgrounds=tuple(backgrounds),
        references=get_references(path, data),
        approximate=approximate,
        note=get_str(path, data, "note", default=""),
        path=str(path),
        aliases=tuple(aliases),
        provenance=_parse_provenance(path, data),
        source_class=source_class,
        pulsar=pulsar,
    )


def load_file(path: str | Path) -> SourceCard:
    """Parse and validate one source card file (anywhere on disk)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"source card file not found: {path}")
    return _parse_source(path, read_toml(path))


#: The tables of a card that :func:`load_with_tables` may replace.
REPLACEABLE_TABLES = ("window", "signal", "backgrounds", "e_ref")


def load_with_tables(name_or_path: str | Path, tables: Mapping[str, Any],
                     where: str) -> SourceCard:
    """A card (built-in name or path) with some of its tables replaced, then validated.

    ``tables`` may hold ``window`` (its keys replace the card's, e.g. only ``e_max``),
    ``signal`` (its ``template`` and ``spectrum`` sub-tables each replace the card's),
    ``backgrounds`` (the whole list) and ``e_ref``; the result is parsed and validated as a
    card file would be, and errors name ``where`` (e.g. ``candidates.toml: candidate[2]``)
    and the key.

    Raises
    ------
    KeyError
        For an unknown card name.
    CardError
        For a key outside :data:`REPLACEABLE_TABLES` or a card the replacement makes invalid.
    """
    where_path = Path(where)
    extra = sorted(set(tables) - set(REPLACEABLE_TABLES))
    if extra:
        raise CardError(where_path, extra[0], "only " + ", ".join(REPLACEABLE_TABLES)
                        + " of a card can be replaced here")
    data = dict(read_toml(Path(registry.resolve("sources", name_or_path))))
    for key, value in tables.items():
        if key in ("window", "signal"):
            if not isinstance(value, Mapping):
                raise CardError(where_path, key, f"expected a table, got {_short(value)}")
            data[key] = {**dict(data.get(key) or {}), **dict(value)}
        else:
            data[key] = value
    return _parse_source(where_path, data)


@functools.cache
def _load_cached(path: str) -> SourceCard:
    return load_file(path)


def available() -> list[str]:
    """Names of the built-in source cards, in a stable order (sorted by file name)."""
    return registry.canonical_names("sources")


def load(name_or_path: str | Path | SourceCard) -> SourceCard:
    """Load a source card by built-in name (case-insensitive) or by file path.

    Raises
    ------
    KeyError
        For an unknown name; the message lists the available names.
    CardError
        For a malformed card; the message names the file and the key.
    """
    if isinstance(name_or_path, SourceCard):
        return name_or_path
    return _load_cached(registry.resolve("sources", name_or_path))


def source_model(card: SourceCard | str | Path) -> SourceModel:
    """The :class:`SourceModel` pytree of a card (object, built-in name or path)."""
    return load(card).model()


# the older names (same objects)
load_source = load
load_source_file = load_file
available_sources = available
