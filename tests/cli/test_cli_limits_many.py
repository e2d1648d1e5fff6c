"""``bayeslag limits --model A,B,...``: one call, one object per card, the per-card numbers."""

from __future__ import annotations

import json

import pytest

from bayeslag.cli import main


def _json(capsys, argv):
    assert main(argv) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip()]
    assert len(lines) == 1
    return json.loads(lines[0])


@pytest.fixture(scope="module")
def grb_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("many") / "grb.fits"
    assert main(["simulate", "--source", "grb090510_lat", "--model", "JP", "--lag", "0",
                 "--seed", "5", "--out", str(path)]) == 0
    return path


def test_several_cards_one_call_equal_single_calls(grb_file, capsys):
    capsys.readouterr()
    base = ["limits", "--events", str(grb_file), "--source", "grb090510_lat", "--json"]
    many = _json(capsys, [*base, "--model", "JP,SpaM,DSR2", "--model", "CInd"])
    assert isinstance(many, list) and [m["model"] for m in many] == ["JP", "SpaM", "DSR2",
                                                                       "CInd"]
    for obj in many:
        one = _json(capsys, [*base, "--model", obj["model"]])
        assert isinstance(one, dict) and set(one) == set(obj)
        for key in ("lambda_min", "lambda_lim_low", "lambda_lim_high", "neg2logL_min"):
            assert obj[key] == pytest.approx(one[key], rel=1e-12, abs=0), (obj["model"], key)
    # text output: one block per card
    assert main([*base[:-1], "--model", "JP,DSR2"]) == 0
    out = capsys.readouterr().out
    assert out.count("model JP (order 1)") == 1 and out.count("model DSR2 (order 1)") == 1


@pytest.mark.parametrize(("extra", "message"), [
    (["--model", "JP,,DSR2"], "empty name"),
    (["--model", "JP,NoSuchCard"], "NoSuchCard"),
    (["--model", "JP", "--model", "JP"], "given twice"),
    (["--model", "JP,DSR2", "--param", "zeta=1"], "zeta"),
    (["--model", "JP,DSR2", "--profile-out", "p.csv"], "one --model"),
])
def test_bad_model_lists_are_refused(grb_file, capsys, tmp_path, monkeypatch, extra, message):
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    rc = main(["limits", "--events", str(grb_file), "--source", "grb090510_lat", *extra])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "p.csv").exists()
