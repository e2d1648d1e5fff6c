"""The report of any results folder: ``report.md`` and ``report.html`` from its stored files.

:func:`write_folder_report` (``bayeslag report DIR``) recognises what wrote a results folder —
from the files present and the ``"command"`` of its provenance record — and writes its report
from those files alone (nothing of the physics is recomputed):

``paper``
    ``bayeslag reproduce`` (``tables/study_summary.json``): delegated to
    :func:`bayeslag.report.paper.rerender_report`.
``intrinsic``
    A part of ``bayeslag intrinsic`` (``results.json``): ``results.md`` and ``results.html``
    (:func:`intrinsic_markdown`, what the command itself writes).
``real``
    One analysis of ``bayeslag real`` (``limits.json``, ``posterior.json``; H.E.S.S. runs with
    ``runs.json``): frequentist and Bayesian limits per card, Bayes factors, figures.
``real-selection``
    The GRB 090510 selection study of ``bayeslag real`` (``selection.json``).
``coverage``
    JSON files of ``bayeslag coverage --out`` (one report for the folder, all files).
``kappa``
    Fig. 1 of ``bayeslag kappa --plot`` (``NAME.provenance.json`` beside the figure).
``events``
    ``bayeslag events --json`` output (``summary.json``) with its light curve
    (``NAME.provenance.json`` of ``--light-curve``).

Every report starts with its finding, shows its numbers in Markdown tables
(:func:`bayeslag.report.markdown.table`) with units in the headers, links the folder's
figures relatively and ends with the recorded command, revision and package versions, and the
``bayeslag report`` command that rendered it (when it did). Numbers: a value with an
uncertainty (λ_min and the limits of a 3.84 interval, posterior quantiles, a mean and its
standard error) to the decimal of the uncertainty's second significant digit, Λ with as many
significant digits as the λ it comes from, everything else to three significant figures
(:func:`bayeslag.report.markdown.sig`).
"""

from __future__ import annotations

import json
import math
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from bayeslag._internal.numbers import finite as _finite
from bayeslag._internal.numbers import significant_figures
from bayeslag.report.markdown import code, lambda_unit, prior_text, sig, table

__all__ = ["KINDS", "folder_kind", "intrinsic_markdown", "write_folder_report"]

#: What :func:`folder_kind` recognises, and what each needs.
KINDS: dict[str, str] = {
    "paper": "tables/study_summary.json (bayeslag reproduce)",
    "intrinsic": "results.json + provenance.json (bayeslag intrinsic)",
    "real": "limits.json + posterior.json + provenance.json (bayeslag real)",
    "real-selection": "selection.json + provenance.json (bayeslag real, part selection)",
    "coverage": "JSON files with 'results' and 'provenance' (bayeslag coverage --out)",
    "kappa": "NAME.provenance.json of bayeslag kappa --plot beside NAME.png",
    "events": "summary.json + NAME.provenance.json of bayeslag events --json --light-curve",
}

#: z of the 95 % two-sided interval: Δ(−2 ln L) = 3.84 is ±1.96 σ (as the CLI prints σ)
_Z95 = 1.959963984540054
#: z of a 90 % central interval (the 5 % and 95 % quantiles of a posterior)
_Z90 = 1.6448536269514722


# ----------------------------------------------------------------------------------------------
# reading a folder


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None


def _subcommand(record: Mapping[str, Any] | None) -> str | None:
    """``real`` of ``bayeslag real --data ...``; None without a usable command."""
    command = (record or {}).get("command")
    if not isinstance(command, str):
        return None
    try:
        words = shlex.split(command)
    except ValueError:
        words = command.split()
    if len(words) >= 2 and Path(words[0]).name == "bayeslag":
        return words[1]
    return None


def _figure_records(folder: Path) -> dict[str, dict[str, Any]]:
    """``NAME.provenance.json`` files (of ``kappa --plot``, ``events --light-curve``) by NAME."""
    out = {}
    for p in sorted(folder.glob("*.provenance.json")):
        doc = _read_json(p)
        if isinstance(doc, dict):
            out[p.name.removesuffix(".provenance.json")] = doc
    return out


def _coverage_files(folder: Path) -> dict[str, dict[str, Any]]:
    out = {}
    for p in sorted(folder.glob("*.json")):
        if p.name.endswith(".provenance.json") or p.name.startswith("."):
            continue
        doc = _read_json(p)
        if (isinstance(doc, dict) and isinstance(doc.get("results"), list)
                and _subcommand(doc.get("provenance")) == "coverage"):
            out[p.name] = doc
    return out


def folder_kind(folder: str | Path) -> str:
    """What wrote a results folder: a key of :data:`KINDS`.

    Raises
    ------
    FileNotFoundError, NotADirectoryError
        No such folder.
    ValueError
        A folder of none of the known kinds (naming the folder, what it holds and what was
        expected).
    """
    folder = Path(folder)
    if not folder.exists():
        raise FileNotFoundError(f"bayeslag report: no folder {folder}")
    if not folder.is_dir():
        raise NotADirectoryError(f"bayeslag report: {folder} is not a folder")
    if (folder / "tables" / "study_summary.json").is_file():
        return "paper"
    prov = folder / "provenance.json"
    record = _read_json(prov) if prov.is_file() else None
    sub = _subcommand(record)
    if (folder / "results.json").is_file() and sub in ("intrinsic", None) and record:
        return "intrinsic"
    if sub == "real" or (record and sub is None):
        if (folder / "selection.json").is_file():
            return "real-selection"
        if (folder / "limits.json").is_file() and (folder / "posterior.json").is_file():
            return "real"
    if _coverage_files(folder):
        return "coverage"
    figures = {k: _subcommand(v) for k, v in _figure_records(folder).items()}
    if "events" in figures.values() and (folder / "summary.json").is_file():
        return "events"
    if "kappa" in figures.values():
        return "kappa"
    present = sorted(p.name + ("/" if p.is_dir() else "") for p in folder.iterdir()
                     if not p.name.startswith("."))
    found = f"it holds {', '.join(present[:12])}{' ...' if len(present) > 12 else ''}" \
        if present else "it is empty"
    what = f" (provenance command: {record['command']!r})" if record and record.get(
        "command") else ""
    raise ValueError(f"bayeslag report: {folder} is not a results folder it knows{what}: "
                     f"{found}; expected one of: " + "; ".join(KINDS.values()))


# ----------------------------------------------------------------------------------------------
# numbers


def _digits(value: Any, uncertainty: Any) -> int:
    """Significant figures that put ``value``'s last digit at ``uncertainty``'s second digit.

    Three when there is no usable uncertainty; between 1 and 6 (the rule of the CLI's
    printed numbers, :func:`bayeslag._internal.numbers.significant_figures`).
    """
    return significant_figures(value, uncertainty, sig=2, fallback=3, lowest=1, highest=6)


def _by(value: Any, uncertainty: Any, none: str = "unbounded") -> str:
    """``value`` rounded by its uncertainty (:func:`_digits`, :func:`sig`)."""
    if value is None:
        return none
    return sig(value, _digits(value, uncertainty))


def _scale(gev: Any, planck: float, digits: int) -> tuple[str, str]:
    """Λ in GeV and in E_P with ``digits`` (2 to 6) significant figures.

    None (the interval leaves out every λ of that sign, or the λ limit is unbounded):
    ``unbounded``, as the README's tables write it.
    """
    if gev is None or not _finite(gev):
        return "unbounded", "unbounded"
    n = min(6, max(2, digits))
    return sig(gev, n), sig(gev / planck, n)


def _interval_sigma(low: Any, high: Any) -> float | None:
    """σ ≈ (high − low) / (2 × 1.96) of a bounded 3.84 interval."""
    if _finite(low) and _finite(high) and high > low:
        return (high - low) / (2 * _Z95)
    return None


def _ln_b(x: Any) -> str:
    """A ln B to three decimals at most (finer digits say nothing on Jeffreys' scale)."""
    return "—" if not _finite(x) else sig(round(x, 3), 3)


def _cfg(x: Any) -> str:
    """A configuration value as given (``0.0001``, ``[0.5, 1.45]``)."""
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        short = f"{x:g}"
        return short if float(short) == x else repr(x)
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_cfg(v) for v in x) + "]"
    if x is None:
        return "—"
    return str(x)


def _range(pair: Any, factor: float = 1.0) -> str:
    if not isinstance(pair, (list, tuple)) or len(pair) != 2:
        return _cfg(pair)
    return f"{pair[0] * factor:g}–{pair[1] * factor:g}"


def _planck() -> float:
    from bayeslag.physics import PLANCK_ENERGY_GEV

    return float(PLANCK_ENERGY_GEV)


def _order_of(rows: Sequence[Mapping[str, Any]]) -> int | None:
    orders = {r.get("order") for r in rows}
    return orders.pop() if len(orders) == 1 else None


# ----------------------------------------------------------------------------------------------
# common pieces


def _images(folder: Path, names: Sequence[str] | None = None) -> list[str]:
    """PNG files of the folder (those of ``names`` that exist, else all), sorted."""
    if names is not None:
        return [n for n in names if (folder / n).is_file()]
    return sorted(p.name for p in folder.glob("*.png"))


def _provenance_md(records: Sequence[tuple[str, Mapping[str, Any]]], files: Sequence[str],
                   rendered_by: str | None, attribution: str | None = None) -> list[str]:
    """``## Provenance``: per record its command, revision, date; the versions; the renderer."""
    lines = ["## Provenance", ""]
    for label, rec in records:
        what = f"{label}: " if label else ""
        lines.append(f"- {what}command {code(rec.get('command', '(not recorded)'))}, revision "
                     f"{code(rec.get('git_revision', 'unknown'))}, "
                     f"{rec.get('created_utc', 'date not recorded')}, Python "
                     f"{rec.get('python', '?')}")
    lines.append("")
    versions = [dict(rec.get("versions") or {}) for _, rec in records]
    if versions and all(v == versions[0] for v in versions):
        lines += ["Package versions: " + (", ".join(f"{k} {v}" for k, v in versions[0].items())
                                          or "(not recorded)"), ""]
    else:
        for (label, _), v in zip(records, versions, strict=True):
            lines += [f"Package versions ({label}): " + (", ".join(
                f"{k} {x}" for k, x in v.items()) or "(not recorded)"), ""]
    if files:
        lines += ["Files read: " + ", ".join(code(f) for f in files) + ".", ""]
    if attribution:
        lines += [attribution, ""]
    if rendered_by:
        lines += [f"This report was rendered from those files by {code(rendered_by)} "
                  "(nothing recomputed).", ""]
    return lines


def _config_table(rows: Sequence[tuple[str, Any]]) -> list[str]:
    return [*table(["setting", "value"], [[k, v] for k, v in rows if v is not None]), ""]


def _data_files(folder: Path, names: Sequence[str]) -> list[str]:
    return [n for n in names if (folder / n).exists()]


def _attribution(*texts: Any) -> str | None:
    if any("hess" in json.dumps(t, default=str).lower() for t in texts):
        from bayeslag.events import HESS_DR1_ATTRIBUTION

        return HESS_DR1_ATTRIBUTION
    return None


# ----------------------------------------------------------------------------------------------
# bayeslag real: one analysis


def _limits_table(limits: Sequence[Mapping[str, Any]], planck: float) -> list[str]:
    order = _order_of(limits)
    unit = lambda_unit(order)
    rows = []
    for r in limits:
        lo, hi = r.get("lambda_lim_low"), r.get("lambda_lim_high")
        s = _interval_sigma(lo, hi)
        if s is None and _finite(lo) != _finite(hi):  # one bounded side: its distance
            side = lo if _finite(lo) else hi
            s = abs(side - r["lambda_min"]) / _Z95 if _finite(r.get("lambda_min")) else None
        sub = _scale(r.get("Lambda_limit_subluminal_GeV"), planck, _digits(hi, s))
        sup = _scale(r.get("Lambda_limit_superluminal_GeV"), planck, _digits(lo, s))
        rows.append([r["model"], r.get("order"), r.get("num_events"),
                     _by(r.get("lambda_min"), s, none="—"), _by(lo, s), _by(hi, s),
                     "—" if s is None else sig(s, 2), *sub, *sup,
                     "yes" if r.get("excludes_zero") else "no"])
    header = ["card", "I", "events", f"λ_min [{unit}]", f"λ_lim,low [{unit}]",
              f"λ_lim,high [{unit}]", f"σ [{unit}]", "Λ > [GeV], subluminal",
              "Λ > [E_P], subluminal", "Λ > [GeV], superluminal", "Λ > [E_P], superluminal",
              "λ = 0 outside the interval"]
    return [*table(header, rows), ""]


def _posterior_table(post: Sequence[Mapping[str, Any]], ref: str, planck: float) -> list[str]:
    order = _order_of(post)
    unit = lambda_unit(order)
    rows = []
    for r in post:
        q05, q50, q95 = r.get("lambda_q05"), r.get("lambda_median"), r.get("lambda_q95")
        s = (q95 - q05) / (2 * _Z90) if _finite(q05) and _finite(q95) and q95 > q05 else None
        sub = _scale(r.get("Lambda_bayes_subluminal_GeV"), planck, _digits(q95, s))
        sup = _scale(r.get("Lambda_bayes_superluminal_GeV"), planck, _digits(q05, s))
        rows.append([r["model"], sig(r.get("prior_half_width")), _by(q05, s, "—"),
                     _by(q50, s, "—"), _by(q95, s, "—"), *sub, *sup,
                     _ln_b(r.get(f"ln_B_vs_{ref}")), _ln_b(r.get("ln_kappa_ratio"))])
    header = ["card", f"prior half-width [{unit}]", f"λ 5 % [{unit}]", f"λ median [{unit}]",
              f"λ 95 % [{unit}]", "Λ > [GeV], subluminal", "Λ > [E_P], subluminal",
              "Λ > [GeV], superluminal", "Λ > [E_P], superluminal",
              f"ln B(card vs {ref})", f"ln(|κ_{ref}| / |κ_card|)"]
    return [*table(header, rows), ""]


def _real_title(record: Mapping[str, Any], folder: Path) -> str:
    cfg = record.get("config") or {}
    a = cfg.get("analysis") or {}
    if a.get("title"):
        return str(a["title"])
    if cfg.get("sources"):
        return f"Real data combined: {len(cfg['sources'])} data sets"
    return f"Real data: {folder.name}"


def _real_finding(limits: Sequence[Mapping[str, Any]], post: Sequence[Mapping[str, Any]],
                  ref: str, planck: float) -> list[str]:
    lines = ["## Finding", ""]
    lim = next((r for r in limits if r["model"] == ref), limits[0] if limits else None)
    if lim is not None:
        lo, hi = lim.get("lambda_lim_low"), lim.get("lambda_lim_high")
        s = _interval_sigma(lo, hi)
        sub = _scale(lim.get("Lambda_limit_subluminal_GeV"), planck, _digits(hi, s))
        sup = _scale(lim.get("Lambda_limit_superluminal_GeV"), planck, _digits(lo, s))
        unit = lambda_unit(lim.get("order"))
        text = (f"**{lim['model']}: λ_min = {_by(lim.get('lambda_min'), s, '—')} {unit}, "
                f"95 % interval [{_by(lo, s)}, {_by(hi, s)}] {unit}** "
                f"({lim.get('num_events')} events; frequentist, Δ(−2 ln L) = 3.84)")
        bounds = []
        if sub[0] != "unbounded":
            bounds.append(f"Λ > {sub[0]} GeV ({sub[1]} E_P) subluminal")
        if sup[0] != "unbounded":
            bounds.append(f"Λ > {sup[0]} GeV ({sup[1]} E_P) superluminal")
        lines += [text + (": " + ", ".join(bounds) if bounds else "") + ".", ""]
        p = next((r for r in post if r["model"] == lim["model"]), None)
        if p is not None:
            q05, q95 = p.get("lambda_q05"), p.get("lambda_q95")
            sp = (q95 - q05) / (2 * _Z90) if _finite(q05) and _finite(q95) and q95 > q05 \
                else None
            bsub = _scale(p.get("Lambda_bayes_subluminal_GeV"), planck, _digits(q95, sp))
            bsup = _scale(p.get("Lambda_bayes_superluminal_GeV"), planck, _digits(q05, sp))
            parts = []
            if bsub[0] != "unbounded":
                parts.append(f"Λ > {bsub[0]} GeV ({bsub[1]} E_P) subluminal")
            if bsup[0] != "unbounded":
                parts.append(f"Λ > {bsup[0]} GeV ({bsup[1]} E_P) superluminal")
            lines += [f"Bayesian ({lim['model']}'s own uniform prior, 5 % and 95 % "
                      f"quantiles of λ: [{_by(q05, sp, '—')}, {_by(q95, sp, '—')}] {unit}): "
                      + (", ".join(parts) if parts else "no limit on Λ") + ".", ""]
    excl = [r["model"] for r in limits if r.get("excludes_zero")]
    if excl:
        lines += [f"**The 95 % interval leaves λ = 0 out for {', '.join(excl)}** (of "
                  f"{len(limits)} cards): these data prefer a lag of one sign; read the notes "
                  "below before taking it for a propagation effect.", ""]
    else:
        lines += [f"λ = 0 lies inside the 95 % interval of every card ({len(limits)}): no "
                  "lag is detected.", ""]
    if post:
        best = max(post, key=lambda r: r.get(f"ln_B_vs_{ref}") or -math.inf)
        val = best.get(f"ln_B_vs_{ref}")
        if _finite(val):
            lines += [f"Largest Bayes factor against {ref} under one common λ prior: "
                      f"ln B({best['model']} vs {ref}) = {_ln_b(val)}.", ""]
    return lines


def _real_markdown(folder: Path, rendered_by: str | None) -> str:
    planck = _planck()
    record = _read_json(folder / "provenance.json")
    limits = _read_json(folder / "limits.json").get("limits") or []
    pdoc = _read_json(folder / "posterior.json")
    post = pdoc.get("posteriors") or []
    ref = pdoc.get("reference_model") or "JP"
    cfg = record.get("config") or {}
    a = cfg.get("analysis") or {}
    lines = [f"# {_real_title(record, folder)}", ""]
    lines += _real_finding(limits, post, ref, planck)
    notes = list(pdoc.get("notes") or [])
    per_card = [(r["model"], n) for r in limits for n in (r.get("notes") or [])]
    if notes or per_card:
        lines += ["Notes recorded with the results:", ""]
        lines += [f"- {n}" for n in notes]
        lines += [f"- {m}: {n}" for m, n in per_card]
        lines += [""]
    lines += ["## Frequentist limits", "",
              "λ_min and the 95 % limits from −2 ln L(λ_lim) = −2 ln L(λ_min) + 3.84; σ ≈ "
              "(λ_lim,high − λ_lim,low) / (2 × 1.96) sets the digits shown; lower limits on Λ "
              "for both signs of λ, in GeV and in E_P = 1.22089 × 10¹⁹ GeV. \"unbounded\": for λ, "
              "the curve never rises by 3.84 on that side; for Λ, no finite limit on that "
              "side (the interval leaves out every λ of that sign, or its λ limit is "
              "unbounded).", "",
              *_limits_table(limits, planck)]
    prior = pdoc.get("prior") or {}
    prior_line = ""
    if prior.get("kind"):
        ptext = prior_text({"dist": prior["kind"], **(prior.get("params") or {})},
                           _order_of(post))
        prior_line = (f" ln Z and ln B under one common prior for every card, {ptext} "
                      f"({prior.get('origin', '')}).")
    lines += ["## Bayesian limits and Bayes factors", "",
              "Grid posteriors of λ under each card's own uniform prior (± the half-width "
              "shown): the 5 %, 50 % and 95 % quantiles and the lower limits on Λ from the "
              "95 % quantile (subluminal) and the 5 % quantile (superluminal)." + prior_line
              + f" ln B(card vs {ref}) = ln Z_card − ln Z_{ref} (positive favours the card); "
              f"ln(|κ_{ref}| / |κ_card|) is what a wide flat prior alone gives for one source.",
              "", *_posterior_table(post, ref, planck)]
    figs = _images(folder, ["light_curve.png", "posterior_lambda.png"])
    captions = {"light_curve.png": "Light curve of the template band with the template, and "
                "the fit-band photons' energies against time",
                "posterior_lambda.png": "Posterior densities of λ per card (dashed: 5 % and "
                "95 % quantiles)"}
    if figs:
        lines += ["## Figures", ""]
        for f in figs:
            lines += [f"{captions[f]}:", "", f"![{captions[f]}]({f})", ""]
    runs_path = folder / "runs.json"
    if runs_path.is_file():
        lines += _runs_md(_read_json(runs_path))
    setting: list[tuple[str, Any]] = []
    if a:
        setting += [("redshift z", _cfg(a.get("redshift"))),
                    ("RA, Dec [deg]", f"{_cfg(a.get('ra'))}, {_cfg(a.get('dec'))}"
                     if a.get("ra") is not None else None),
                    ("reference time [s, mission time]", _cfg(a.get("reference"))
                     if a.get("reference") is not None else None),
                    ("time window [s]", _range(a.get("t_window")) if a.get("t_window")
                     else None),
                    ("template band [TeV]", _range(a.get("template_band"))),
                    ("fit band [TeV]", _range(a.get("fit_band"))),
                    ("template", _cfg(a.get("template"))),
                    ("background", _cfg(a.get("background")) if a.get("background")
                     else None),
                    ("ON region", f"PSF × {_cfg(a['psf_k'])}" if a.get("psf_k") else
                     (f"{_cfg(a['on_radius'])} deg" if a.get("on_radius") else None)),
                    ("data", _cfg(a.get("file") or a.get("folder")))]
    if cfg.get("sources"):
        setting.append(("data sets", ", ".join(cfg["sources"])))
    setting += [("cards", ", ".join(cfg.get("models") or [r["model"] for r in limits])),
                ("H0 [km s⁻¹ Mpc⁻¹], Ω_m", f"{_cfg(cfg.get('H0'))}, {_cfg(cfg.get('Om0'))}")]
    lines += ["## Configuration", "", *_config_table(setting)]
    files = _data_files(folder, ["limits.json", "limits.csv", "posterior.json",
                                 "posterior.csv", "runs.json", "runs_jp.csv", "run_cards.json",
                                 "card.toml", "events.csv", "profiles", "provenance.json"])
    lines += _provenance_md([("", record)], files, rendered_by, _attribution(cfg))
    return "\n".join(lines)


def _runs_md(doc: Mapping[str, Any]) -> list[str]:
    runs = doc.get("runs") or []
    build = doc.get("build") or {}
    lines = ["## Per run (JP)", ""]
    if build:
        idx = build.get("spectral_index")
        err = build.get("spectral_index_err")
        rows = [("ON events", build.get("num_on_events")),
                ("fit events", build.get("num_fit_events")),
                ("spectral index", f"{_by(idx, err, '—')} ± {sig(err, 2)}" if _finite(err)
                 else sig(idx)),
                ("background fraction", sig(build.get("background_fraction"))),
                ("background spectral index", sig(build.get("background_index"))),
                ("template band [TeV]", _range(build.get("template_band_tev"))),
                ("fit band [TeV]", _range(build.get("fit_band_tev"))),
                ("runs analysed", ", ".join(str(r) for r in build.get("runs") or []))]
        lines += ["The data sets built from the runs:", "",
                  *_config_table([(k, v) for k, v in rows if v is not None])]
    if runs:
        unit = lambda_unit(1)
        rows = []
        for r in runs:
            lo, hi = r.get("lambda_lim_low"), r.get("lambda_lim_high")
            s = _interval_sigma(lo, hi)
            how = {"irf": "IRF", "naive": "no IRF"}.get(r.get("likelihood"),
                                                        r.get("likelihood"))
            rows.append([r.get("obs_id"), how, r.get("num_events"),
                         _by(r.get("lambda_min"), s, "—"), _by(lo, s), _by(hi, s),
                         "yes" if r.get("excludes_zero") else "no"])
        lines += ["Each run alone with JP (`runs_jp.csv`), with the IRF likelihood and "
                  "without it (the same photons, a template not corrected for exposure; "
                  "\"unbounded\": the curve never rises by 3.84 on that side):", "",
                  *table(["run", "likelihood", "events", f"λ_min [{unit}]",
                          f"λ_lim,low [{unit}]", f"λ_lim,high [{unit}]",
                          "λ = 0 outside the interval"], rows), ""]
    return lines


# ----------------------------------------------------------------------------------------------
# bayeslag real: the selection study


def _selection_markdown(folder: Path, rendered_by: str | None) -> str:
    record = _read_json(folder / "provenance.json")
    rows = _read_json(folder / "selection.json").get("rows") or []
    ok = [r for r in rows if "error" not in r]
    failed = [r for r in rows if "error" in r]
    model = ok[0].get("model", "JP") if ok else "JP"
    unit = lambda_unit(1)
    variants = (record.get("config") or {}).get("variants") or []
    title = next((v[1].get("title") for v in variants if isinstance(v, list) and len(v) == 2
                  and isinstance(v[1], dict) and v[1].get("title")), None)
    source = str(title).split(",")[0] if title else folder.name
    lines = [f"# {source}: the limits under other selections ({model})", "", "## Finding",
             ""]
    base = next((r for r in ok if r.get("variant") == "baseline"), ok[0] if ok else None)
    sub = [r["Lambda_limit_subluminal_EP"] for r in ok
           if _finite(r.get("Lambda_limit_subluminal_EP"))]
    if base is not None and sub:
        lines += [f"**Baseline: Λ > {sig(base.get('Lambda_limit_subluminal_EP'), 2)} E_P "
                  f"(subluminal, frequentist)**; over the {len(ok)} selections that could be "
                  f"fitted the limit ranges from {sig(min(sub), 2)} to {sig(max(sub), 2)} E_P "
                  f"({len(ok) - len(sub)} without a bounded limit"
                  + (f", {len(failed)} not fitted" if failed else "") + ").", ""]
    warned = [r["variant"] for r in ok if r.get("warnings")]
    if warned:
        lines += [f"Selections whose fit recorded warnings: {', '.join(warned)}.", ""]
    trows = []
    for r in ok:
        lo, hi = r.get("lambda_lim_low"), r.get("lambda_lim_high")
        s = _interval_sigma(lo, hi)
        trows.append([r.get("variant"), _range(r.get("t_window")),
                      _range(r.get("template_band_tev"), 1e3), _range(r.get("fit_band_tev"),
                                                                      1e3),
                      r.get("template"), r.get("on_region"),
                      f"{r.get('num_template_events')} / {r.get('num_fit_events')}",
                      _by(r.get("lambda_min"), s, "—"), _by(lo, s), _by(hi, s),
                      sig(r.get("Lambda_limit_subluminal_EP"), 2)
                      if r.get("Lambda_limit_subluminal_EP") is not None else "unbounded",
                      sig(r.get("Lambda_limit_superluminal_EP"), 2)
                      if r.get("Lambda_limit_superluminal_EP") is not None else "unbounded",
                      sig(r.get("Lambda_bayes_subluminal_EP"), 2)
                      if r.get("Lambda_bayes_subluminal_EP") is not None else "unbounded",
                      r.get("warnings", 0)])
    lines += ["## Selections", "",
              "One choice changed at a time from the baseline; λ to the second digit of σ ≈ "
              "(λ_lim,high − λ_lim,low) / (2 × 1.96), Λ in E_P = 1.22089 × 10¹⁹ GeV to two "
              "figures (\"unbounded\": the curve never rises by 3.84 on that side, no finite "
              "limit on Λ there).",
              "",
              *table(["selection", "window [s]", "template band [GeV]", "fit band [GeV]",
                      "template", "ON region", "template / fit events", f"λ_min [{unit}]",
                      f"λ_lim,low [{unit}]", f"λ_lim,high [{unit}]",
                      "Λ > [E_P], subluminal", "Λ > [E_P], superluminal",
                      "Λ > [E_P], subluminal, Bayesian", "warnings"], trows), ""]
    if failed:
        lines += ["Not fitted:", "", *(f"- {r['variant']}: {r['error']}" for r in failed), ""]
    lines += _provenance_md([("", record)], _data_files(folder, ["selection.json",
                                                                 "selection.csv",
                                                                 "provenance.json"]),
                            rendered_by)
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# bayeslag coverage


def _card_order(name: Any) -> int | None:
    try:
        from bayeslag.cards import load

        return int(load(str(name)).order)
    except Exception:  # a card that no longer loads: the unit stays s TeV⁻ᴵ
        return None


def _coverage_markdown(folder: Path, rendered_by: str | None) -> str:
    docs = _coverage_files(folder)
    lines = [f"# Validation: coverage of the 3.84 interval and bias of λ_min ({folder.name})",
             "", "## Finding", ""]
    finding, sections = [], []
    for name, doc in docs.items():
        res = doc.get("results") or []
        order = _card_order(doc.get("model_injected"))
        unit = lambda_unit(order)
        off = [r for r in res if not (r["coverage_ci95"][0] <= 0.95 <= r["coverage_ci95"][1])]
        covs = ", ".join(f"{r['data']} {sig(r['coverage'], 3)}" for r in res)
        finding.append(f"- {code(name)} (λ = {sig(doc.get('lambda_true'), 6)} {unit} "
                       f"injected with {doc.get('model_injected')}, boost "
                       f"{_cfg(doc.get('boost'))}, {doc.get('num_realizations')} "
                       f"realisations): coverage {covs}; "
                       + ("**0.95 lies inside every exact 95 % interval**" if not off else
                          f"**0.95 lies outside the exact 95 % interval for "
                          f"{', '.join(r['data'] for r in off)}**") + ".")
        rows = []
        for r in res:
            sem = r.get("lambda_min_sem")
            mean = _by(r.get("lambda_min_mean"), sem, "—")
            rows.append([r["data"], r.get("analysis_model"), sig(r["coverage"], 3),
                         f"[{sig(r['coverage_ci95'][0], 3)}, {sig(r['coverage_ci95'][1], 3)}]",
                         r.get("num_covering"), r.get("num_unbounded"),
                         f"{mean} ± {sig(sem, 2)}" if _finite(sem) else mean,
                         _by(r.get("bias"), sem, "—"),
                         f"{_by(r.get('lambda_min_median'), sem, '—')} "
                         f"[{sig(r.get('lambda_min_q16'))}, {sig(r.get('lambda_min_q84'))}]",
                         sig(r.get("median_interval_half_width"))])
        sections += [f"### {code(name)}", "",
                     f"Sources {', '.join(doc.get('sources') or [])}; injected card "
                     f"{doc.get('model_injected')}, λ_true = {sig(doc.get('lambda_true'), 6)} "
                     f"{unit}, boost {_cfg(doc.get('boost'))}, {doc.get('num_realizations')} "
                     f"realisations, seed {doc.get('seed')}.", "",
                     *table(["data", "analysed with", "coverage", "exact 95 % interval",
                             "covering", "unbounded", f"mean λ_min ± s.e. [{unit}]",
                             f"bias [{unit}]", f"median λ_min [16 %, 84 %] [{unit}]",
                             f"median half-width [{unit}]"], rows), ""]
    lines += [*finding, "",
              "Coverage: the fraction of realisations whose 3.84 interval holds the injected "
              "λ (nominal 0.95), with its exact (Clopper–Pearson) 95 % interval; bias: mean "
              "λ_min − λ_true; the mean and the bias to the second digit of the standard "
              "error.", "", "## Results", "", *sections]
    records = [(name, doc.get("provenance") or {}) for name, doc in docs.items()]
    lines += _provenance_md(records, list(docs), rendered_by)
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# bayeslag kappa --plot, bayeslag events --light-curve


def _kappa_markdown(folder: Path, rendered_by: str | None) -> str:
    recs = {k: v for k, v in _figure_records(folder).items() if _subcommand(v) == "kappa"}
    lines = ["# κ_*(z) of the dispersion cards (the paper's Fig. 1)", "", "## Finding", ""]
    setting = []
    for stem, rec in recs.items():
        cfg = rec.get("config") or {}
        models = ", ".join(cfg.get("models") or [])
        lines += [f"The dimensionless light-distance function κ_*(z) = H0 κ(z) of {models} "
                  f"(H0 = {_cfg(cfg.get('H0'))} km s⁻¹ Mpc⁻¹, Ω_m = {_cfg(cfg.get('Om0'))}), "
                  "with the identity κ_* = z for reference; the lag of a photon of energy E "
                  "is Δt = λ κ_*(z) E^I.", ""]
        for img in _images(folder, [f"{stem}.png"]):
            lines += [f"![κ_*(z), {models}]({img})", ""]
        setting += [("figure", ", ".join(code(p.name) for p in sorted(folder.glob(
            f"{stem}.*")) if not p.name.endswith(".json"))), ("cards", models),
            ("H0 [km s⁻¹ Mpc⁻¹]", _cfg(cfg.get("H0"))), ("Ω_m", _cfg(cfg.get("Om0"))),
            ("Ω_Λ", _cfg(cfg.get("Ode0")))]
    lines += ["## Configuration", "", *_config_table(setting)]
    lines += _provenance_md([(f"{k}.png", v) for k, v in recs.items()],
                            [f"{k}.provenance.json" for k in recs], rendered_by)
    return "\n".join(lines)


def _events_markdown(folder: Path, rendered_by: str | None) -> str:
    s = _read_json(folder / "summary.json")
    recs = {k: v for k, v in _figure_records(folder).items() if _subcommand(v) == "events"}
    cfg = next(iter(recs.values()), {}).get("config") or {}
    who = ", ".join(str(x) for x in (s.get("source"), s.get("instrument")) if x)
    n = s.get("num_events")
    lines = [f"# Event list: {who or folder.name}", "", "## Finding", ""]
    span_h = None
    if _finite(s.get("time_max_s")) and _finite(s.get("time_min_s")):
        span_h = (s["time_max_s"] - s["time_min_s"]) / 3600.0
    on = cfg.get("on_region_deg")
    lines += [f"**{n} events**" + (f" within {_cfg(on)}° of the source" if on else "")
              + (f" over {sig(span_h)} h" if span_h is not None else "")
              + (f" (MJD {sig(s.get('time_min_mjd'), 9)}–{sig(s.get('time_max_mjd'), 9)})"
                 if _finite(s.get("time_min_mjd")) else "")
              + f", {sig(s.get('energy_min_tev'))}–{sig(s.get('energy_max_tev'))} TeV.", ""]
    imgs = []
    for p in s.get("light_curve") or []:
        name = Path(p).name
        if name.endswith(".png") and (folder / name).is_file():
            imgs.append(name)
    imgs = imgs or _images(folder)
    for img in imgs:
        width = cfg.get("bin_width_s")
        lines += [f"Light curve{f' ({_cfg(width)} s bins)' if width else ''}:", "",
                  f"![light curve]({img})", ""]
    rows = [("events", n), ("rows", s.get("num_rows")),
            ("time range [s since MJDREF]", f"{sig(s.get('time_min_s'), 10)}–"
             f"{sig(s.get('time_max_s'), 10)}" if _finite(s.get("time_min_s")) else None),
            ("duration [h]", sig(span_h) if span_h is not None else None),
            ("energy range [TeV]", f"{sig(s.get('energy_min_tev'))}–"
             f"{sig(s.get('energy_max_tev'))}"),
            ("source (RA, Dec) [deg]", f"{_cfg(s.get('ra_obj'))}, {_cfg(s.get('dec_obj'))}"
             if s.get("ra_obj") is not None else None),
            ("ON region radius [deg]", _cfg(on) if on else None),
            ("MJDREF, time system", f"{_cfg(s.get('mjdref'))}, {s.get('timesys')}"
             if s.get("mjdref") is not None else None),
            ("units in the files", ", ".join(f"{k} [{v}]" for k, v in
                                             (s.get("units_found") or {}).items()) or None),
            ("origin", s.get("origin"))]
    lines += ["## Summary", "", *_config_table(rows)]
    if s.get("notes"):
        lines += ["Notes of the reader:", "", *(f"- {x}" for x in s["notes"]), ""]
    lines += _provenance_md([(f"{k}.png", v) for k, v in recs.items()],
                            ["summary.json", *(f"{k}.provenance.json" for k in recs)],
                            rendered_by, _attribution(s, cfg))
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# bayeslag intrinsic


def intrinsic_markdown(part: str, res: Mapping[str, Any], record: Mapping[str, Any],
                       rendered_by: str | None = None) -> str:
    """``results.md`` of a part of ``bayeslag intrinsic`` from its results and provenance.

    Parameters
    ----------
    part : the part's name (``degeneracy``, ...)
    res : its ``results.json`` (``table``: the Markdown lines of its table(s); ``wall_s``;
        ``figure`` where it drew one)
    record : its provenance record (``config`` with ``boost``, ``seed``, ``num_chains``,
        ``num_warmup``, ``num_samples``)
    rendered_by : the ``bayeslag report`` command line, when that renders it
    """
    if "table" not in res:
        raise ValueError(f"intrinsic part {part!r}: results.json has no 'table'")
    cfg = record.get("config") or {}
    lines = [f"# Intrinsic lags: {part}", "", *res["table"], ""]
    if res.get("figure"):
        lines += [f"![{part}: posterior draws]({res['figure']})", ""]
    what = ("Real photons (see results/real); " if part == "real" else
            f"Boosted ({float(cfg.get('boost', 10.0)):g}×) simulations of the four paper "
            f"sources, seed {cfg.get('seed')}; ")
    lines += [what + f"NUTS {cfg.get('num_chains')} × ({cfg.get('num_warmup')} + "
              f"{cfg.get('num_samples')}) on the μ interpolant; {res.get('wall_s')} s.", ""]
    lines += _provenance_md([("", record)], ["results.json", "provenance.json"], rendered_by,
                            record.get("data_attribution"))
    return "\n".join(lines)


def _intrinsic_report(folder: Path, rendered_by: str | None) -> tuple[Path, Path]:
    from bayeslag.report.html import write_report

    record = _read_json(folder / "provenance.json")
    res = _read_json(folder / "results.json")
    part = (record.get("config") or {}).get("part") or folder.name
    md = intrinsic_markdown(part, res, record, rendered_by)
    return write_report(folder, md, f"Intrinsic lags: {part}", stem="results")


# ----------------------------------------------------------------------------------------------
# the entry point


_WRITERS = {"real": (_real_markdown, "bayeslag real"),
            "real-selection": (_selection_markdown, "bayeslag real: selection"),
            "coverage": (_coverage_markdown, "bayeslag coverage"),
            "kappa": (_kappa_markdown, "bayeslag kappa"),
            "events": (_events_markdown, "bayeslag events")}


def write_folder_report(folder: str | Path, *, rendered_by: str | None = None,
                        draw: bool = False) -> tuple[Path, Path]:
    """Write a results folder's report (Markdown and HTML) from its stored files.

    Parameters
    ----------
    folder : path
        A results folder of one of the :data:`KINDS`.
    rendered_by : str, optional
        The command that renders it (``bayeslag report DIR``), said at the end of the report.
    draw : bool
        ``bayeslag reproduce`` folders only: draw Figs. 2–4 again
        (:func:`bayeslag.report.paper.rerender_report`); otherwise the figures there are kept.

    Returns
    -------
    (Path, Path)
        The Markdown and the HTML file (``report.md``/``report.html``; ``results.md``/
        ``results.html`` for ``bayeslag intrinsic``).

    Raises
    ------
    ValueError
        An unknown kind of folder (:func:`folder_kind`) or a malformed file.
    """
    folder = Path(folder)
    kind = folder_kind(folder)
    if kind == "paper":
        from bayeslag.report.paper import rerender_report

        written = rerender_report(folder, draw=draw)
        md = next(p for p in written if Path(p).name == "report.md")
        page = next(p for p in written if Path(p).name == "report.html")
        return Path(md), Path(page)
    if kind == "intrinsic":
        return _intrinsic_report(folder, rendered_by)
    from bayeslag.report.html import write_report

    make, title = _WRITERS[kind]
    try:
        md = make(folder, rendered_by)
    except (KeyError, TypeError, AttributeError, IndexError) as exc:
        raise ValueError(f"bayeslag report: {folder} ({kind}): a file lacks what "
                         f"{KINDS[kind]} should hold: {type(exc).__name__}: {exc}") from None
    return write_report(folder, md, title)
