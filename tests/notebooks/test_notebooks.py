"""The notebooks run: each jupytext percent script under notebooks/ is executed with nbclient
in a fresh kernel with ``BAYESLAG_FAST=1`` (short chains), and its paired .ipynb holds the
same cells."""

from __future__ import annotations

import os

import pytest

from conftest import NOTEBOOKS_DIR


def _read(path):
    import jupytext

    return jupytext.read(path)


def _sources(nb):
    return [(c.cell_type, c.source.strip()) for c in nb.cells]


@pytest.mark.parametrize("name", ["posterior", "compare"])
def test_notebook_is_paired(name):
    import nbformat

    script = _read(NOTEBOOKS_DIR / f"{name}.py")
    paired = nbformat.read(NOTEBOOKS_DIR / f"{name}.ipynb", as_version=4)
    assert _sources(script) == _sources(paired), (
        f"notebooks/{name}.ipynb is out of date: run "
        f"`jupytext --to ipynb notebooks/{name}.py -o notebooks/{name}.ipynb`")


# executing a notebook takes 19 s (posterior) and ~50 s (compare) of one worker: its kernel
# compiles every estimator afresh; slow, run by .ci/run, so that the default run stays inside
# 5 minutes on two cores (test_notebook_is_paired still checks them in the default run)
@pytest.mark.slow
@pytest.mark.parametrize("name", ["posterior", "compare"])
def test_notebook_executes(name, tmp_path, monkeypatch):
    from nbclient import NotebookClient

    monkeypatch.setenv("BAYESLAG_FAST", "1")
    nb = _read(NOTEBOOKS_DIR / f"{name}.py")
    client = NotebookClient(nb, timeout=900, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}})
    client.execute(env=dict(os.environ))
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []) if o.get("output_type") == "stream")
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    assert "wrote" in text
    if name == "posterior":
        assert "lambda_upper95_subluminal" in text
        assert len(images) >= 6  # two posterior figures and four dashboard PNGs
    else:
        assert "ln B(JP vs DSR2)" in text and "ln Z" in text
        assert len(images) >= 2  # the ln B plot and the λ posteriors
