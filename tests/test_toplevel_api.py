"""The top-level Python API (issue 16): ``bl.limits``, ``bl.fit``, ``bl.compare``,
``bl.simulate`` and friends, with one ``import bayeslag as bl``.

Checked: each name resolves, is callable and documents a one-line example; ``bl.simulate`` and
``bl.compare`` are the layer modules themselves, callable, however they were first imported;
``import bayeslag`` (and ``bayeslag --help``) load none of the heavy layers; the functions
forward to what the CLI commands use (``bayeslag.simulate.simulate``,
``bayeslag.frequentist.lag_limits`` / ``lag_limits_many``, ``bayeslag.workflows.run_fit``,
``bayeslag.compare.compare_models`` / ``bayeslag.workflows.run_compare``) with the same
numbers, converting astropy Quantities and cosmologies on the way.
"""

from __future__ import annotations

import inspect
import json
import subprocess
import sys

import astropy.units as u
import numpy as np
import pytest
from astropy.cosmology import FlatLambdaCDM

import bayeslag as bl
from bayeslag.physics import Cosmology

from conftest import GRB, simulated_batch

#: Modules ``import bayeslag`` must not load. JAX itself is loaded: bayeslag/__init__ imports
#: bayeslag._internal.config (the float64 switch) and the physics, as before issue 16.
HEAVY = ("numpyro", "astropy", "matplotlib", "arviz", "arviz_plots", "bayeslag.likelihood",
         "bayeslag.simulate", "bayeslag.compare", "bayeslag.frequentist", "bayeslag.workflows",
         "bayeslag.inference", "bayeslag.evidence", "bayeslag.sources", "bayeslag.events")

ENTRY_POINTS = ("limits", "fit", "compare", "simulate", "compare_models", "simulate_events",
                "reproduce")


def _loaded_after(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; return the json it prints last."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=180, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------------------------------
# names, docstrings, lightness


@pytest.mark.parametrize("name", ENTRY_POINTS)
def test_entry_point_resolves_is_callable_and_shows_an_example(name):
    obj = getattr(bl, name)
    assert callable(obj)
    call = type(obj).__call__ if inspect.ismodule(obj) else obj
    doc = inspect.getdoc(call) or ""
    short = {"compare_models": "compare", "simulate_events": "simulate"}.get(name, name)
    assert "Example: ``" in doc and f"bl.{short}(" in doc, doc
    assert name in dir(bl)


def test_simulate_and_compare_are_the_callable_layer_modules():
    """``bl.simulate``/``bl.compare`` stay the modules (their functions unchanged)."""
    import bayeslag.compare as cmp_module
    import bayeslag.simulate as sim_module

    assert bl.simulate is sim_module and bl.compare is cmp_module
    assert inspect.ismodule(bl.simulate) and callable(bl.simulate)
    assert list(inspect.signature(bl.simulate.simulate).parameters)[:4] == [
        "rng_key", "source", "model", "lam"]
    assert list(inspect.signature(bl.simulate).parameters)[:3] == ["source", "model", "lam"]
    assert list(inspect.signature(bl.compare).parameters)[:2] == ["data", "models"]
    assert callable(bl.compare.compare_models) and bl.compare.Comparison


def test_import_bayeslag_stays_light():
    """``import bayeslag`` and reading the entry points load no heavy layer (nor astropy);
    ``bl.simulate`` loads its module on first access, callable whichever import came first."""
    code = (
        "import json, sys\n"
        "import bayeslag as bl\n"
        f"heavy = {HEAVY!r}\n"
        "after_import = [m for m in heavy if m in sys.modules]\n"
        "fs = [bl.limits, bl.fit, bl.compare_models, bl.simulate_events, bl.reproduce]\n"
        "after_names = [m for m in heavy if m in sys.modules]\n"
        "import bayeslag.compare\n"  # a plain submodule import, not through bl.compare
        "sim = bl.simulate\n"
        "print(json.dumps({'after_import': after_import, 'after_names': after_names,\n"
        "    'jax': 'jax' in sys.modules, 'simulate_loaded': 'bayeslag.simulate' in sys.modules,\n"
        "    'compare_callable': callable(bayeslag.compare),\n"
        "    'numpyro_after_access': 'numpyro' in sys.modules}))\n"
    )
    got = _loaded_after(code)
    assert got["after_import"] == [] and got["after_names"] == []
    assert got["simulate_loaded"] and got["compare_callable"]
    assert not got["numpyro_after_access"]
    assert got["jax"]  # the current behaviour (float64 switch at import), recorded


def test_cli_help_stays_light():
    """``bayeslag --help`` loads none of the heavy layers."""
    code = (
        "import contextlib, io, json, sys\n"
        "from bayeslag.cli.main import main\n"
        "buf = io.StringIO()\n"
        "with contextlib.redirect_stdout(buf):\n"
        "    try:\n"
        "        main(['--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
        f"heavy = {HEAVY!r}\n"
        "print(json.dumps({'loaded': [m for m in heavy if m in sys.modules],\n"
        "                  'usage': 'usage' in buf.getvalue()}))\n"
    )
    got = _loaded_after(code)
    assert got["usage"] and got["loaded"] == []


# ----------------------------------------------------------------------------------------------
# forwarding, with the numbers of the layers


def test_simulate_equals_the_layer_function_and_converts_lambda():
    """``bl.simulate(source, model, λ, seed=)`` is ``simulate(seed, source, model, λ)``; a λ
    Quantity in s/GeV is 1e3 × the number in s/TeV (order 1)."""
    from bayeslag.simulate import simulate

    ref = simulated_batch(GRB, 3, 34.6)
    got = bl.simulate(GRB, "JP", 34.6, seed=3)
    np.testing.assert_array_equal(got.time, ref.time)
    np.testing.assert_array_equal(got.energy, ref.energy)
    same = bl.simulate(GRB, "JP", 0.0346 * u.s / u.GeV, seed=3)
    np.testing.assert_allclose(same.time, ref.time, rtol=1e-12)
    assert np.array_equal(bl.simulate_events(GRB, "JP", 34.6, seed=3).time,
                          simulate(3, GRB, "JP", 34.6).time)
    with pytest.raises(u.UnitConversionError, match=r"^lam .*order-2"):
        bl.simulate(GRB, "JP2", 34.6 * u.s / u.TeV, seed=3)


@pytest.fixture(scope="module")
def grb_data():
    batch = simulated_batch(GRB, 3, 34.6)
    return [(batch.event_list(0), GRB)]


@pytest.mark.slow  # ~5 s (three limit searches compiled); run by .ci/run
def test_limits_equals_lag_limits_and_takes_a_list_of_cards(grb_data):
    """``bl.limits`` is what ``bayeslag limits`` computes: lag_limits for one card,
    lag_limits_many for a list."""
    from bayeslag.frequentist import lag_limits
    from bayeslag.likelihood import event_data
    from bayeslag.sources import load as load_source

    card = load_source(GRB)
    ref = lag_limits([(event_data(grb_data[0][0], card), card)], "JP")
    got = bl.limits(grb_data, "JP")
    assert got.to_dict() == ref.to_dict()
    many = bl.limits(grb_data, ["JP", "SpaM"])
    assert [r.model for r in many] == ["JP", "SpaM"]
    assert many[0].lambda_lim_high == pytest.approx(ref.lambda_lim_high, rel=1e-9)


def test_limits_takes_an_astropy_cosmology(grb_data):
    """cosmo=FlatLambdaCDM(70, 0.3, Tcmb0=0) gives the numbers of Cosmology.flat(70, 0.3)."""
    ours = bl.limits(grb_data, "JP", cosmo=Cosmology.flat(70.0, 0.3))
    astro = bl.limits(grb_data, "JP", cosmo=FlatLambdaCDM(H0=70, Om0=0.3, Tcmb0=0))
    assert astro.H0 == 70.0 and astro.to_dict() == ours.to_dict()
    with pytest.raises(TypeError, match="cosmo must be a bayeslag Cosmology"):
        bl.limits(grb_data, "JP", cosmo={"H0": 70})


def test_fit_and_compare_forward_to_the_workflows(grb_data, monkeypatch, tmp_path):
    """``bl.fit`` → run_fit, ``bl.compare`` → compare_models (or run_compare with out_dir),
    with (EventData, SourceCard) pairs and the cosmology converted (the heavy runs themselves
    are tested in tests/workflows, tests/compare and tests/cli)."""
    import bayeslag.workflows
    from bayeslag.likelihood import EventData
    from bayeslag.sources import SourceCard

    seen = {}

    def fake(name, result):
        def record(pairs, model, **kwargs):
            seen[name] = (pairs, model, kwargs)
            return result
        return record

    monkeypatch.setattr(bayeslag.workflows, "run_fit", fake("fit", {"ok": 1}))
    monkeypatch.setattr(bl.compare, "compare_models", fake("compare", "comparison"))
    monkeypatch.setattr(bayeslag.workflows, "run_compare", fake("run_compare", ("cmp", {})))
    astro = FlatLambdaCDM(H0=70, Om0=0.3, Tcmb0=0)

    assert bl.fit(grb_data, "JP", out_dir=tmp_path, cosmo=astro, num_samples=10) == {"ok": 1}
    pairs, model, kwargs = seen["fit"]
    assert isinstance(pairs[0][0], EventData) and isinstance(pairs[0][1], SourceCard)
    assert model == "JP" and kwargs["out_dir"] == tmp_path and kwargs["num_samples"] == 10
    assert kwargs["cosmo"] == Cosmology.flat(70.0, 0.3)

    assert bl.compare(grb_data, ["JP", "nolag"], cosmo=astro) == "comparison"
    pairs, models, kwargs = seen["compare"]
    assert models == ["JP", "nolag"] and kwargs["cosmo"] == Cosmology.flat(70.0, 0.3)
    assert isinstance(pairs[0][0], EventData)

    assert bl.compare(grb_data, ["JP", "nolag"], out_dir=tmp_path) == "cmp"
    assert seen["run_compare"][2]["out_dir"] == tmp_path
