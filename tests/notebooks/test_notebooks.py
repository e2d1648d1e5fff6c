"""The notebooks run: each jupytext percent script under notebooks/ is executed with nbclient
in a fresh kernel with ``BAYESLAG_FAST=1`` (short chains, fewer cards), and its paired .ipynb
holds the same cells.

An executed notebook must tell its story to the end without noise: no error output, nothing
on stderr (warnings, progress bars), its formulas in Markdown, and a last cell that states the
conclusion with the numbers the run computed (a Markdown display). ``real`` analyses the
Fermi-LAT photons of GRB 090510 (skips without ``../shared/data``) and must say so cleanly,
without an error, when the data folder is absent.
"""

from __future__ import annotations

import os
import re

import pytest

from conftest import DATA_DIR, NOTEBOOKS_DIR

NOTEBOOKS = ["posterior", "compare", "real"]


def _read(path):
    import jupytext

    return jupytext.read(path)


def _sources(nb):
    return [(c.cell_type, c.source.strip()) for c in nb.cells]


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_is_paired(name):
    import nbformat

    script = _read(NOTEBOOKS_DIR / f"{name}.py")
    paired = nbformat.read(NOTEBOOKS_DIR / f"{name}.ipynb", as_version=4)
    assert _sources(script) == _sources(paired), (
        f"notebooks/{name}.ipynb is out of date: run "
        f"`jupytext --to ipynb notebooks/{name}.py -o notebooks/{name}.ipynb`")


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_tells_its_story(name):
    """The static part: formulas in LaTeX, the fast mode explained, a conclusion at the end."""
    nb = _read(NOTEBOOKS_DIR / f"{name}.py")
    markdown = "\n".join(c.source for c in nb.cells if c.cell_type == "markdown")
    assert re.search(r"\$[^$]*\\(lambda|Lambda|kappa)[^$]*\$", markdown), "no LaTeX formula"
    assert "**Fast mode.**" in markdown and "BAYESLAG_FAST=1" in markdown
    if name != "real":  # the real-data notebook runs no sampler
        assert "diagnostics" in markdown and "draws" in markdown
    assert nb.cells[-2].cell_type == "markdown" and "## Conclusion" in nb.cells[-2].source
    assert nb.cells[-1].cell_type == "code" and "Markdown(" in nb.cells[-1].source


def _execute(name, tmp_path, monkeypatch, **env):
    from nbclient import NotebookClient

    monkeypatch.setenv("BAYESLAG_FAST", "1")
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    nb = _read(NOTEBOOKS_DIR / f"{name}.py")
    client = NotebookClient(nb, timeout=900, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}})
    client.execute(env=dict(os.environ))
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert not errors, errors
    stderr = "".join(o.get("text", "") for o in outputs
                     if o.get("output_type") == "stream" and o.get("name") == "stderr")
    assert not stderr, f"notebooks/{name}: output on stderr:\n{stderr}"
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    markdown = "".join(o.get("data", {}).get("text/markdown", "") for o in outputs)
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    conclusion = "".join(o.get("data", {}).get("text/markdown", "")
                         for o in nb.cells[-1].get("outputs", []))
    return text, markdown, images, conclusion


# executing a notebook takes 16 s (posterior) and 90 s (compare) of one worker on the shared
# 2-core machine: its kernel compiles every estimator afresh; slow, run by .ci/run, so that the
# default run stays inside 5 minutes on two cores (the pairing and the static story checks
# above stay in the default run)
@pytest.mark.slow
@pytest.mark.parametrize("name", ["posterior", "compare"])
def test_notebook_executes(name, tmp_path, monkeypatch):
    text, markdown, images, conclusion = _execute(name, tmp_path, monkeypatch)
    assert "wrote" in text
    if name == "posterior":
        assert "lambda_upper95_subluminal" in text
        assert len(images) >= 6  # two posterior figures and four dashboard PNGs
        # the numbers of this run, and the fast mode's failed diagnostics said as such
        assert "injected JP lag" in conclusion and "Sampler diagnostics: fail" in conclusion
    else:
        assert "ln B(JP vs DSR2)" in text and "ln Z" in text
        assert len(images) >= 2  # the report's ln B plot and λ posteriors, embedded
        assert "](log_bayes_factors.png)" not in markdown  # the links are resolved
        assert re.search(r"ln B\(\\mathrm\{JP\}.*DSR2.* = -?\d+\.\d\d", conclusion)


# 37-55 s: the GRB 090510 part of `bayeslag real` for two cards (card, limits, grid
# posteriors), then the H.E.S.S. runs' cards and limits, alone and with the burst
@pytest.mark.slow
def test_real_notebook_executes(data_dir, tmp_path, monkeypatch):
    text, markdown, images, conclusion = _execute("real", tmp_path, monkeypatch,
                                                  BAYESLAG_DATA_DIR=str(data_dir))
    assert "wrote" in text and "light_curve.png" in text
    assert len(images) >= 3  # light curve, likelihood profiles, posterior of λ
    assert "select_psf_region" in markdown and "95 % limits" in markdown
    assert "JP posterior" in conclusion and "No data" not in conclusion
    assert re.search(r"\\Lambda > \d+\.?\d*\\,E", conclusion)
    # the H.E.S.S. part: the DL3 runs' cards with the IRF likelihood, alone and with the burst
    assert re.search(r"3 of 15 runs analysed \(OBS_ID 33789, 33790, 33791\), \d+ fit-band ON",
                     text)
    assert "| JP | H.E.S.S. runs |" in markdown and "| JP | H.E.S.S. + GRB 090510 |" in markdown
    assert "PKS 2155-304" in conclusion and "H.E.S.S. runs and GRB 090510 together" in conclusion


@pytest.mark.slow
def test_real_notebook_without_data(tmp_path, monkeypatch):
    """No data folder: a message cell says so, nothing fails."""
    absent = tmp_path / "no-data-here"
    assert not absent.exists() and DATA_DIR != absent
    _, markdown, images, conclusion = _execute("real", tmp_path, monkeypatch,
                                               BAYESLAG_DATA_DIR=str(absent))
    assert "No data: the analysis is skipped" in markdown and str(absent) in markdown
    assert "nothing was computed" in conclusion
    assert not images
