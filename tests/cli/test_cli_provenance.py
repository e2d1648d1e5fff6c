"""The command line a result records (provenance ``command``) is the one that was run."""

from __future__ import annotations

import json
import shlex

import pytest

from bayeslag.cli import main

GRB = "grb090510_lat"


@pytest.fixture(scope="module")
def coverage_run(tmp_path_factory):
    """``coverage --out 'a folder/cov.json' --analysis-model ''``: a space and an empty word."""
    folder = tmp_path_factory.mktemp("prov") / "a folder"
    folder.mkdir()
    out = folder / "cov.json"
    argv = ["coverage", "--source", GRB, "--realizations", "2", "--analysis-model", "",
            "--out", str(out)]
    assert main(argv) == 0
    return argv, json.loads(out.read_text())["provenance"]


def test_the_cli_hands_its_own_arguments_to_the_provenance(coverage_run):
    """In-process calls record their argv, not the argv of the Python process (pytest's)."""
    argv, prov = coverage_run
    assert prov["config"]["argv"] == argv
    assert prov["command"].startswith("bayeslag coverage --source grb090510_lat")


def test_recorded_command_is_runnable(coverage_run):
    """shlex.split(command) gives back the words, the empty one and the spaced path included."""
    argv, prov = coverage_run
    assert "--analysis-model ''" in prov["command"]
    assert shlex.split(prov["command"]) == ["bayeslag", *argv]


def test_plot_provenance_records_the_command(tmp_path, capsys):
    argv = ["kappa", "--plot", str(tmp_path / "fig 1.png"), "--model", "JP", "--model", "SpaM"]
    assert main(argv) == 0
    prov = json.loads((tmp_path / "fig 1.provenance.json").read_text())
    assert shlex.split(prov["command"]) == ["bayeslag", *argv]
