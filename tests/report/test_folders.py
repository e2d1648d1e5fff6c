"""The report of every results folder (bayeslag.report.folders, ``bayeslag report``).

Each kind of folder is built in ``tmp_path`` from minimal JSON in the format its command
writes (taken from the committed folders under results/), rendered, and checked: every
Markdown table parses (markdown-it-py, GitHub tables) with as many cells in each row as in
its header, the numbers shown are those of the JSON (rounded as documented: to the second
significant digit of the uncertainty, values worked out by hand below), every image link
resolves, the provenance ends the report. An unknown folder is refused with a message naming
it and what was expected. The committed folders are rendered again into copies and compared
with the committed reports (so a stale report fails), and the command is run in-process.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from markdown_it import MarkdownIt

from bayeslag.cli.main import main
from bayeslag.report.folders import KINDS, folder_kind, intrinsic_markdown, write_folder_report
from bayeslag.report.html import markdown_to_html

from conftest import REPO_ROOT

VERSIONS = {"bayeslag": "0.1.0", "numpy": "2.5.5"}

#: committed results folders without a reproduce study, and where their report goes
COMMITTED = ("intrinsic/degeneracy", "intrinsic/discrimination", "intrinsic/misspecification",
             "real/combined", "real/grb080916c-lat", "real/grb090510-lat",
             "real/grb090510-selection", "real/hess-dr1-pks2155", "validation", "kappa",
             "hess-dr1-pks2155")

PNG = (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00\x00\x01\x00\x00\x00\x01\x08\x06\x00\x00"
       b"\x00\x1f\x15\xc4\x89\x00\x00\x00\rIDATx\x9cc\xf8\xff\xff?\x00\x05\xfe\x02\xfe\xa7"
       b"\x9a\xa0\xa0\x00\x00\x00\x00IEND\xaeB`\x82")


def _record(command: str, config: dict | None = None) -> dict:
    return {"command": command, "config": config or {}, "git_revision": "abc123",
            "versions": VERSIONS, "python": "3.12.1", "platform": "Linux",
            "created_utc": "2026-12-15T12:00:00+00:00"}


def _write(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=1), encoding="utf-8")


def tables(md: str) -> list[list[list[str]]]:
    """Every table of the Markdown as markdown-it-py parses it: rows of cell texts."""
    tokens = MarkdownIt("commonmark").enable("table").parse(md)
    out: list[list[list[str]]] = []
    for i, t in enumerate(tokens):
        if t.type == "table_open":
            out.append([])
        elif t.type == "tr_open":
            out[-1].append([])
        elif t.type in ("th_open", "td_open"):
            out[-1][-1].append(tokens[i + 1].content if tokens[i + 1].type == "inline" else "")
    return out


def check_page(folder: Path, md_path: Path, html_path: Path) -> list[list[list[str]]]:
    """Shape checks shared by every report; returns its tables."""
    md = md_path.read_text(encoding="utf-8")
    parsed = tables(md)
    assert parsed, f"{md_path}: no table"
    for t in parsed:
        widths = {len(r) for r in t}
        assert len(widths) == 1, (md_path, t[0], widths)
    # as many tables in the Markdown as there are blocks of `|` lines: none failed to parse
    blocks = re.findall(r"(?:^\|.*\n)+", md, flags=re.M)
    assert len(blocks) == len(parsed), md_path
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    for src in links:
        assert not re.match(r"^[a-z]+:|^/", src), src
        assert (folder / src).is_file(), f"{md_path}: image {src} missing"
    assert "## Provenance" in md
    assert html_path.read_text(encoding="utf-8") == markdown_to_html(
        md, re.search(r"<title>(.*?)</title>", html_path.read_text(encoding="utf-8")).group(1))
    return parsed


def row_of(parsed, first: str) -> list[str]:
    return next(r for t in parsed for r in t if r and r[0] == first)


# ----------------------------------------------------------------------------------------------
# synthetic folders, one per kind


def real_folder(root: Path) -> Path:
    f = root / "grb-lat"
    lim = {"model": "JP", "order": 1, "num_events": 15, "lambda_min": -1.114626399228505,
           "lambda_lim_low": -21.521333052468634, "lambda_lim_high": 7.84331035715173,
           "Lambda_limit_subluminal_GeV": 5.389249435003956e19,
           "Lambda_limit_subluminal_EP": 4.414197376507266,
           "Lambda_limit_superluminal_GeV": 1.9640770303488262e19,
           "Lambda_limit_superluminal_EP": 1.6087256266730223, "minimum_at_scan_edge": False,
           "kappa_star": [1.0007785161658065], "crossings": [-21.52, 7.84],
           "infinite_fraction": 0.0, "excludes_zero": False, "notes": [], "seconds": 1.0}
    lim2 = {**lim, "model": "DSR2 | x", "lambda_min": 868.0, "lambda_lim_low": 47.6,
            "lambda_lim_high": 1048.7, "Lambda_limit_superluminal_GeV": None,
            "Lambda_limit_superluminal_EP": None, "excludes_zero": True,
            "notes": ["λ_lim,low ≥ 0: the interval excludes every superluminal λ"]}
    _write(f / "limits.json", {"limits": [lim, lim2]})
    post = {"model": "JP", "order": 1, "prior_half_width": 76.4,
            "lambda_q05": -18.702019125005226, "lambda_median": -5.03136574894015,
            "lambda_q95": 5.224462327871747, "Lambda_bayes_subluminal_GeV": 8.090699723364585e19,
            "Lambda_bayes_subluminal_EP": 6.626886716546605,
            "Lambda_bayes_superluminal_GeV": 2.2601600195309834e19,
            "Lambda_bayes_superluminal_EP": 1.8512396854188202, "mass_beyond_3_intervals": 0.0,
            "common_prior_half_width": 2500.0, "log_evidence": 78.9341974662135,
            "num_nodes": 524, "seconds": 1.0, "ln_B_vs_JP": 0.0, "ln_kappa_ratio": 0.0}
    post2 = {**post, "model": "DSR2 | x", "ln_B_vs_JP": 3.0581724295453085,
             "ln_kappa_ratio": 3.488751372772047}
    _write(f / "posterior.json", {"prior": {"kind": "uniform", "params": {
        "low": -2500.0, "high": 2500.0}, "origin": "compare default"}, "reference_model": "JP",
        "posteriors": [post, post2], "notes": ["one source: a note"]})
    _write(f / "provenance.json", _record(
        "bayeslag real --data ../shared/data --out results/real --parts grb090510-lat",
        {"analysis": {"key": "grb090510-lat", "title": "GRB 090510, Fermi-LAT photons",
                      "redshift": 0.903, "reference": 263607781.971, "t_window": [0.5, 1.45],
                      "template_band": [0.0001, 0.001], "fit_band": [0.001, 0.05],
                      "template": "kde", "psf_k": 1.6},
         "models": ["JP", "DSR2 | x"], "H0": 73.0, "Om0": 0.315}))
    (f / "posterior_lambda.png").write_bytes(PNG)
    (f / "light_curve.png").write_bytes(PNG)
    return f


def test_real_analysis(tmp_path):
    f = real_folder(tmp_path)
    assert folder_kind(f) == "real"
    md_path, html_path = write_folder_report(f, rendered_by="bayeslag report grb-lat")
    parsed = check_page(f, md_path, html_path)
    md = md_path.read_text(encoding="utf-8")
    # σ = (7.843 + 21.521) / 3.92 = 7.49: λ to 0.1; Λ with the digits of its λ limit (2 for
    # 7.8, 3 for -21.5): 5.39e19 GeV -> 5.4e19 and 4.41 E_P -> 4.4; 1.96e19 GeV, 1.61 E_P
    jp = row_of(parsed, "JP")
    assert jp[:7] == ["JP", "1", "15", "-1.1", "-21.5", "7.8", "7.5"]
    assert jp[7:12] == ["5.4e19", "4.4", "1.96e19", "1.61", "no"]
    # the `|` in a card name is escaped and stays in its cell; a missing Λ is "unbounded"
    dsr = row_of(parsed, "DSR2 | x")
    assert len(dsr) == len(jp) and dsr[9:12] == ["unbounded", "unbounded", "yes"]
    # σ = (1048.7 − 47.6) / 3.92 = 255: λ to units
    assert dsr[3:6] == ["868", "48", "1049"]
    # posterior: (5.224 + 18.702) / (2 × 1.645) = 7.27: to 0.1
    bj = next(r for r in parsed[1] if r[0] == "JP")
    assert bj[1:5] == ["76.4", "-18.7", "-5.0", "5.2"]
    assert next(r for r in parsed[1] if r[0] == "DSR2 | x")[9:] == ["3.06", "3.49"]
    assert md.index("## Finding") < md.index("## Frequentist limits") < md.index(
        "## Provenance")
    assert "**The 95 % interval leaves λ = 0 out for DSR2 | x**" in md
    assert "s TeV⁻¹" in md and "[E_P]" in md and "[GeV]" in md
    assert "DSR2 | x: λ_lim,low ≥ 0" in md and "- one source: a note" in md
    assert "| reference time [s, mission time] | 263607781.971 |" in md
    assert "`bayeslag real --data ../shared/data --out results/real" in md
    assert "`abc123`" in md and "bayeslag 0.1.0, numpy 2.5.5" in md
    assert md.rstrip().endswith("by `bayeslag report grb-lat` (nothing recomputed).")
    assert "![" in md and "(posterior_lambda.png)" in md and "(light_curve.png)" in md


def test_selection_study(tmp_path):
    f = tmp_path / "sel"
    base = {"variant": "baseline", "model": "JP", "t_window": [0.5, 1.45],
            "template_band_tev": [0.0001, 0.001], "fit_band_tev": [0.001, 0.05],
            "template": "kde", "on_region": "psf", "num_template_events": 62,
            "num_fit_events": 15, "lambda_min": -1.114626399228505,
            "lambda_lim_low": -21.521333052468634, "lambda_lim_high": 7.84331035715173,
            "Lambda_limit_subluminal_EP": 4.414197376507266,
            "Lambda_limit_superluminal_EP": 1.6087256266730223,
            "Lambda_bayes_subluminal_EP": 6.626129841500536, "warnings": 0}
    blocks = {**base, "variant": "template blocks", "template": "blocks",
              "lambda_min": -72.11658612487814, "lambda_lim_low": None,
              "lambda_lim_high": None, "Lambda_limit_subluminal_EP": None,
              "Lambda_limit_superluminal_EP": None, "warnings": 1}
    _write(f / "selection.json", {"rows": [base, blocks, {
        "variant": "fit band > 3 GeV", "error": "fit_band holds 3 selected events"}]})
    _write(f / "provenance.json", _record(
        "bayeslag real --data d --out r --parts selection",
        {"variants": [["baseline", {"title": "GRB 090510, Fermi-LAT photons"}]]}))
    assert folder_kind(f) == "real-selection"
    md_path, html_path = write_folder_report(f)
    parsed = check_page(f, md_path, html_path)
    md = md_path.read_text(encoding="utf-8")
    assert row_of(parsed, "baseline")[1:] == [
        "0.5–1.45", "0.1–1", "1–50", "kde", "psf", "62 / 15", "-1.1", "-21.5", "7.8", "4.4",
        "1.6", "6.6", "0"]
    assert row_of(parsed, "template blocks")[8:12] == ["unbounded"] * 4
    assert md.startswith("# GRB 090510: the limits under other selections (JP)")
    assert "- fit band > 3 GeV: fit_band holds 3 selected events" in md
    assert "template blocks" in md.split("## Selections")[0]  # its warning is in the finding
    assert "rendered from those files" not in md  # no renderer named when none is given


def coverage_folder(root: Path) -> Path:
    f = root / "validation"

    def res(data, cov, ci, mean, sem):
        return {"data": data, "analysis_model": "JP", "coverage": cov, "coverage_ci95": ci,
                "num_covering": round(cov * 1000), "num_unbounded": 0,
                "lambda_min_mean": mean, "lambda_min_sem": sem, "lambda_min_median": 34.678,
                "lambda_min_q16": 33.0259, "lambda_min_q84": 36.5123, "bias": mean - 34.62192,
                "median_interval_half_width": 3.41021}

    for name, results, src in (
            ("bias.json", [res("grb090510_lat", 0.955, [0.9402, 0.9670], 34.79085969503557,
                               0.05691489242598881)], "grb090510_lat"),
            ("cov.json", [res("mkn501_magic2005", 0.925, [0.9069, 0.9406], 34.0, 52.5)],
             "mkn501_magic2005")):
        _write(f / name, {"sources": [src], "model_injected": "JP", "lambda_true": 34.62192,
                          "boost": 10.0, "num_realizations": 1000, "seed": 2027,
                          "results": results, "provenance": _record(
                              f"bayeslag coverage --source {src} --out {f / name}")})
    return f


def test_coverage_folder(tmp_path):
    f = coverage_folder(tmp_path)
    assert folder_kind(f) == "coverage"
    md_path, html_path = write_folder_report(f)
    parsed = check_page(f, md_path, html_path)
    md = md_path.read_text(encoding="utf-8")
    assert len(parsed) == 2  # one table per file
    # mean 34.79086 ± 0.05691: to 0.001; bias 0.16894 alike
    assert row_of(parsed, "grb090510_lat")[1:9] == [
        "JP", "0.955", "[0.940, 0.967]", "955", "0", "34.791 ± 0.057", "0.169",
        "34.678 [33.0, 36.5]"]
    assert "**0.95 lies inside every exact 95 % interval**" in md
    assert "**0.95 lies outside the exact 95 % interval for mkn501_magic2005**" in md
    assert md.count("bayeslag coverage --source") == 2


def test_kappa_and_events_folders(tmp_path):
    k = tmp_path / "kappa"
    k.mkdir()
    (k / "kappa_star.png").write_bytes(PNG)
    _write(k / "kappa_star.provenance.json", _record(
        "bayeslag kappa --plot results/kappa/kappa_star.png",
        {"models": ["JP", "DSR2"], "H0": 73.0, "Om0": 0.315, "Ode0": 0.685}))
    assert folder_kind(k) == "kappa"
    parsed = check_page(k, *write_folder_report(k))
    assert row_of(parsed, "cards") == ["cards", "JP, DSR2"]
    assert row_of(parsed, "Ω_m") == ["Ω_m", "0.315"]
    assert "![κ_*(z), JP, DSR2](kappa_star.png)" in (k / "report.md").read_text("utf-8")

    e = tmp_path / "events"
    e.mkdir()
    (e / "light_curve.png").write_bytes(PNG)
    _write(e / "summary.json", {
        "num_events": 15445, "num_rows": 15445, "time_min_s": 175897503.8473692,
        "time_max_s": 175925199.8546281, "time_min_mjd": 53945.85148184455,
        "time_max_mjd": 53946.17203748412, "energy_min_tev": 0.1800619512796402,
        "energy_max_tev": 9.184545516967773, "units_found": {"TIME": "s"},
        "source": "PKS 2155-304", "instrument": "H.E.S.S. Phase I", "origin": "DL3 runs",
        "notes": ["times in s since MJDREF"],
        "light_curve": ["results/hess-dr1-pks2155/light_curve.png"]})
    _write(e / "light_curve.provenance.json", _record(
        "bayeslag events a.fits --on-region 0.11 --light-curve x/light_curve.png --json",
        {"on_region_deg": 0.11, "bin_width_s": 300.0}))
    assert folder_kind(e) == "events"
    parsed = check_page(e, *write_folder_report(e))
    md = (e / "report.md").read_text("utf-8")
    # (175925199.85 − 175897503.85) s = 27696.0 s = 7.69 h
    assert row_of(parsed, "duration [h]") == ["duration [h]", "7.69"]
    assert row_of(parsed, "energy range [TeV]") == ["energy range [TeV]", "0.180–9.18"]
    assert "**15445 events** within 0.11° of the source over 7.69 h" in md
    assert "(light_curve.png)" in md and "H.E.S.S. DL3 public test data" in md


def intrinsic_folder(root: Path) -> Path:
    f = root / "degeneracy"
    table = ["| fit | λ 95 % [s/TeV] | width |", "|---|---|---|",
             "| GRB 090510 alone | [-60.2, 60.5] | 121 |"]
    _write(f / "results.json", {"rows": [{"fit": "GRB 090510 alone",
                                          "lambda_ci95": [-60.2257, 60.4894]}],
                                "table": table, "figure": "joint.png", "wall_s": 136.0})
    _write(f / "provenance.json", _record(
        "bayeslag intrinsic --out results/intrinsic --parts degeneracy",
        {"seed": 2026, "boost": 10.0, "num_warmup": 1000, "num_samples": 1000,
         "num_chains": 4, "part": "degeneracy"}))
    (f / "joint.png").write_bytes(PNG)
    return f


def test_intrinsic_part(tmp_path):
    f = intrinsic_folder(tmp_path)
    assert folder_kind(f) == "intrinsic"
    md_path, html_path = write_folder_report(f, rendered_by="bayeslag report degeneracy")
    assert (md_path.name, html_path.name) == ("results.md", "results.html")
    parsed = check_page(f, md_path, html_path)
    assert parsed[0][1] == ["GRB 090510 alone", "[-60.2, 60.5]", "121"]
    md = md_path.read_text(encoding="utf-8")
    # the text the command wrote before it wrote HTML, then the figure and the provenance
    assert md.startswith("# Intrinsic lags: degeneracy\n\n| fit |")
    assert ("Boosted (10×) simulations of the four paper sources, seed 2026; NUTS 4 × "
            "(1000 + 1000) on the μ interpolant; 136.0 s.") in md
    assert "![degeneracy: posterior draws](joint.png)" in md
    assert "<title>Intrinsic lags: degeneracy</title>" in html_path.read_text("utf-8")
    with pytest.raises(ValueError, match="no 'table'"):
        intrinsic_markdown("x", {}, {})


def test_unknown_and_missing_folders(tmp_path):
    odd = tmp_path / "odd"
    odd.mkdir()
    (odd / "notes.txt").write_text("x")
    with pytest.raises(ValueError) as err:
        folder_kind(odd)
    text = str(err.value)
    assert str(odd) in text and "notes.txt" in text and "expected one of" in text
    for what in KINDS.values():
        assert what in text
    _write(odd / "provenance.json", _record("bayeslag fit --out odd"))
    with pytest.raises(ValueError, match="provenance command: 'bayeslag fit --out odd'"):
        write_folder_report(odd)
    with pytest.raises(FileNotFoundError, match="no folder"):
        folder_kind(tmp_path / "absent")
    _write(tmp_path / "bad" / "limits.json", {"limits": []})
    (tmp_path / "bad" / "provenance.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        folder_kind(tmp_path / "bad")


def test_cli_in_process(tmp_path, capsys):
    real = real_folder(tmp_path)
    cov = coverage_folder(tmp_path)
    assert main(["report", str(real), str(cov)]) == 0
    out = capsys.readouterr().out
    assert f"{real} (real): wrote report.md, report.html" in out
    assert f"{cov} (coverage): wrote report.md, report.html" in out
    md = (cov / "report.md").read_text("utf-8")
    assert f"by `bayeslag report {cov}` (nothing recomputed)" in md
    assert main(["report", "--json", str(real)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["reports"][0]["kind"] == "real"
    # one unknown folder: exit 2, one line naming it, nothing written for the others
    odd = tmp_path / "odd"
    odd.mkdir()
    fresh = intrinsic_folder(tmp_path / "x")
    assert main(["report", str(fresh), str(odd)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("bayeslag report: error:") and str(odd) in err
    assert not (fresh / "results.md").exists()


def test_reproduce_folder_is_delegated(tmp_path):
    src = REPO_ROOT / "results" / "paper-quick"
    if not (src / "tables" / "study_summary.json").is_file():
        pytest.skip("results/paper-quick is not in this checkout")
    f = tmp_path / "paper-quick"
    shutil.copytree(src, f, ignore=shutil.ignore_patterns("*.pdf"))
    assert folder_kind(f) == "paper"
    (f / "report.md").unlink()
    (f / "report.html").unlink()
    assert main(["report", str(f)]) == 0  # figures kept (no --draw): fast
    md = (f / "report.md").read_text("utf-8")
    assert md.startswith("# ") and "## Provenance" in md and "python -m bayeslag.report.paper" in md
    assert (f / "report.html").read_text("utf-8") == markdown_to_html(md, "bayeslag reproduce")
    assert sorted(p.name for p in f.glob("fig*.png")) == sorted(
        p.name for p in src.glob("fig*.png"))


@pytest.mark.parametrize("rel", COMMITTED)
def test_committed_folders(rel, tmp_path):
    """Each committed folder renders, its images resolve, and its committed report is what
    ``bayeslag report results/REL`` writes now (re-render it when this fails)."""
    src = REPO_ROOT / "results" / rel
    if not src.is_dir():
        pytest.skip(f"results/{rel} is not in this checkout")
    f = tmp_path / rel  # the same folder name: titles may name it
    shutil.copytree(src, f)
    md_path, html_path = write_folder_report(f, rendered_by=f"bayeslag report results/{rel}")
    check_page(f, md_path, html_path)
    committed = src / md_path.name
    assert committed.is_file(), f"results/{rel}: no {md_path.name}: bayeslag report results/{rel}"
    assert committed.read_text("utf-8") == md_path.read_text("utf-8"), (
        f"results/{rel}/{md_path.name} is stale: bayeslag report results/{rel}")
    assert (src / html_path.name).read_text("utf-8") == html_path.read_text("utf-8")


@pytest.mark.slow
def test_committed_pages_in_chromium(tmp_path):
    """The new pages as headless Chromium lays them out at 1000 px (tests/report/
    report_pages.py): images loaded and within the page, no horizontal overflow, bordered
    cells, a sans-serif face, no literal ``**``. ~4 s per page: slow."""
    from report_pages import chromium, render

    try:
        exe = chromium(tmp_path)
    except LookupError as exc:
        pytest.skip(str(exc))
    problems = []
    # the folders that bayeslag report does not re-render (their commands write the page)
    written = {"design": "report.html", "pulsar": "results.html",
               "reconstruct": "results.html"}
    for rel in (*COMMITTED, *written):
        folder = REPO_ROOT / "results" / rel
        page = folder / (written.get(rel) or ("results.html" if rel.startswith("intrinsic/")
                                               else "report.html"))
        if not page.is_file():
            if rel in written:
                problems.append(f"{rel}: no {page.name}")
            continue
        res = render(exe, page, tmp_path, width=1000)
        for im in res["images"]:
            if not im["complete"] or im["naturalWidth"] <= 0:
                problems.append(f"{rel}: image {im['src']} did not load")
            if im["right"] > res["viewport"] + 0.5:
                problems.append(f"{rel}: image {im['src']} beyond the viewport")
        if res["scrollWidth"] > res["viewport"] + 1:
            problems.append(f"{rel}: page {res['scrollWidth']} px wide")
        if not res["tables"] or res["cellsWithoutBorder"]:
            problems.append(f"{rel}: {res['tables']} tables, {res['cellsWithoutBorder']} "
                            "cells without a border")
        if "sans-serif" not in res["font"] or res["literalStars"]:
            problems.append(f"{rel}: font {res['font']!r} or literal **")
    assert not problems, problems


def test_intrinsic_command_writes_the_page(tmp_path, monkeypatch):
    """``run_intrinsic`` writes results.md and results.html itself (a part stubbed: the
    NUTS fits are tested in tests/cli/test_cli_intrinsic.py, slow)."""
    import bayeslag.workflows.intrinsic as wf

    table = ["| fit | λ 95 % [s/TeV] |", "|---|---|", "| stub | [-1, 1] |"]
    monkeypatch.setattr(wf, "_degeneracy", lambda out, cfg: {"rows": [], "table": table})
    wf.run_intrinsic(tmp_path, parts=["degeneracy"], command=["intrinsic", "--out", "x"])
    f = tmp_path / "degeneracy"
    parsed = check_page(f, f / "results.md", f / "results.html")
    assert parsed[0][1] == ["stub", "[-1, 1]"]
    md = (f / "results.md").read_text("utf-8")
    assert "`bayeslag intrinsic --out x`" in md and "rendered from those files" not in md
    # and `bayeslag report` writes the same again, naming itself at the end
    write_folder_report(f, rendered_by="bayeslag report d")
    again = (f / "results.md").read_text("utf-8")
    assert again.startswith(md.rstrip("\n")) and again.rstrip().endswith(
        "by `bayeslag report d` (nothing recomputed).")
