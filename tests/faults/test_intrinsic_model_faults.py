"""Fault cases for the intrinsic-lag and sampled-profile tables of a prior file (issue 14).

Each case writes a prior file with one bad ``[intrinsic]`` or ``[template.SOURCE]`` table (or a
source card with a bad ``class``) into ``tmp_path`` and runs ``bayeslag fit`` (``simulate``
for the card) in this process, as ``test_cards.py`` does for the other tables: exit status 2,
one stderr line naming the file and the key, no traceback, no file changed, no output folder.
The table errors come from :mod:`bayeslag.priors`; the model errors (a source not in the fit,
a hierarchical source without a class, template nuisances beside a flexible profile) from
:func:`bayeslag.numpyro_models.build_model`, before anything is sampled.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from faults.faultkit import assert_unchanged, snapshot

GROUP = "cards and prior files"
pytestmark = pytest.mark.faults

GRB = "grb090510_lat"
GRB_DATA = "grb090510_lat_data"  # no `class` in its card
REPO = Path(__file__).resolve().parents[2]


def _events(folder: Path, name: str, e_lo: float, e_hi: float) -> Path:
    rng = np.random.default_rng(1)
    t = rng.uniform(0.55, 1.4, 24)
    e = np.exp(rng.uniform(math.log(e_lo), math.log(e_hi), 24))
    rows = "\n".join(f"{a:.9f},{b:.9g}" for a, b in zip(t, e, strict=True))
    path = folder / name
    path.write_text(f"time [s],energy [TeV]\n{rows}\n")
    return path


@pytest.fixture
def events(tmp_path) -> dict[str, Path]:
    """Small valid event lists of grb090510_lat (1e-4-0.031 TeV) and grb090510_lat_data
    (1e-3-0.05 TeV), window 0.5-1.45 s."""
    return {GRB: _events(tmp_path, "grb.csv", 1.1e-4, 0.03),
            GRB_DATA: _events(tmp_path, "grbdata.csv", 1.1e-3, 0.045)}


def _fit(cli, tmp_path, events, text, sources=(GRB,), *extra):
    prior = tmp_path / "myprior.toml"
    prior.write_text(text)
    pairs = [a for s in sources for a in ("--events", events[s], "--source", s)]
    return cli("fit", *pairs, "--model", "JP", "--prior", prior, "--out", tmp_path / "fit",
               "--num-warmup", "1", "--num-samples", "2", "--num-chains", "2",
               "--no-progress", "--no-dashboard", *extra)


# (prior file text, key the message names, a word it contains, sources of the fit)
CASES = {
    "intrinsic_unknown_mode": ('[intrinsic]\nmode = "both"\n', "intrinsic.mode", "per-source"),
    "intrinsic_unknown_key": ('[intrinsic]\nmood = "x"\n', "intrinsic.mood", "unknown key"),
    "intrinsic_bad_parameterisation": ('[intrinsic]\nparameterisation = "centred"\n',
                                       "intrinsic.parameterisation", "non-centred"),
    "intrinsic_bad_class": (f'[intrinsic.classes]\n{GRB} = "quasar"\n',
                            f"intrinsic.classes.{GRB}", "agn_flare"),
    "intrinsic_tau_vector": (f'[intrinsic.tau]\n{GRB} = {{ dist = "normal", loc = [0.0, 1.0], '
                             'scale = 1.0 }\n', f"intrinsic.tau.{GRB}", "scalar"),
    "intrinsic_tau_scale_nan": (f'[intrinsic.tau]\n{GRB} = {{ dist = "normal", loc = 0.0, '
                                'scale = nan }\n', f"intrinsic.tau.{GRB}.scale", "finite"),
    "population_unknown_class": ('[intrinsic.population.quasar]\nmean = 0.0\n',
                                 "intrinsic.population.quasar", "unknown class"),
    "population_scale_negative_support": (
        '[intrinsic.population.grb]\nscale = { dist = "normal", loc = 1.0, scale = 1.0 }\n',
        "intrinsic.population.grb.scale", "negative"),
    "population_unknown_key": ('[intrinsic.population.grb]\nmedian = 1.0\n',
                               "intrinsic.population.grb.median", "unknown key"),
    "template_unknown_kind": (f'[template.{GRB}]\nkind = "spline"\n', f"template.{GRB}.kind",
                              "flexible"),
    "template_unknown_key": (f'[template.{GRB}]\nkind = "flexible"\ncolour = 1\n',
                             f"template.{GRB}.colour", "unknown key"),
    "template_num_basis_1": (f'[template.{GRB}]\nkind = "flexible"\nnum_basis = 1\n',
                             f"template.{GRB}.num_basis", "integer"),
    "template_num_basis_huge": (f'[template.{GRB}]\nkind = "flexible"\nnum_basis = '
                                f'{10 ** 30}\n', f"template.{GRB}.num_basis", "integer"),
    "template_flexible_key_on_sampled": (f'[template.{GRB}]\nkind = "sampled"\nnum_basis = 8\n',
                                         f"template.{GRB}.num_basis", "only a flexible"),
    "template_length_scale_normal": (
        f'[template.{GRB}]\nkind = "flexible"\nlength_scale = {{ dist = "normal", loc = 0.1, '
        'scale = 0.1 }\n', f"template.{GRB}.length_scale", "positive"),
    "template_amplitude_zero": (f'[template.{GRB}]\nkind = "flexible"\namplitude = 0.0\n',
                                f"template.{GRB}.amplitude", "distribution"),
    # refused by build_model
    "template_unknown_source": ('[template.nosuch]\nkind = "flexible"\n', "template.nosuch",
                                "not part of this fit"),
    "flexible_and_template_nuisance": (
        f'[template.{GRB}]\nkind = "flexible"\n[nuisance.{GRB}]\n"template.means" = '
        '{ dist = "normal", loc = [0.8, 0.95], scale = 0.02 }\n',
        f"nuisance.{GRB}.template.means", "flexible"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_intrinsic_or_template_table(cli, tmp_path, events, case):
    """``bayeslag fit --prior FILE`` with one bad table: one line naming the file and key."""
    text, key, word = CASES[case]
    before = snapshot(tmp_path)
    _fit(cli, tmp_path, events, text).error(2, "myprior.toml", f"'{key}'", word)
    assert_unchanged(before, tmp_path)
    assert not (tmp_path / "fit").exists()


def test_unknown_source_in_intrinsic_tau(cli, tmp_path, events):
    """[intrinsic.tau] names a source not in the fit: one line naming the file and the source
    (the key named is 'intrinsic.nosuch', see tests/numpyro_models/test_intrinsic.py)."""
    before = snapshot(tmp_path)
    _fit(cli, tmp_path, events, '[intrinsic]\nmode = "per-source"\n[intrinsic.tau]\n'
         'nosuch = { dist = "normal", loc = 0.0, scale = 1.0 }\n').error(
        2, "myprior.toml", "nosuch", "not part of this fit")
    assert_unchanged(before, tmp_path)
    assert not (tmp_path / "fit").exists()


def test_hierarchical_source_without_class(cli, tmp_path, events):
    """A hierarchical fit of a source whose card has no class: one line naming the key
    intrinsic.classes.SOURCE (the way out)."""
    before = snapshot(tmp_path)
    _fit(cli, tmp_path, events, '[intrinsic]\nmode = "hierarchical"\n', (GRB, GRB_DATA)).error(
        2, "myprior.toml", f"'intrinsic.classes.{GRB_DATA}'", "no class")
    assert_unchanged(before, tmp_path)
    assert not (tmp_path / "fit").exists()


def test_intrinsic_option_hierarchical_without_class(cli, tmp_path, events):
    """``--intrinsic hierarchical`` over a prior file without [intrinsic]: the same refusal."""
    before = snapshot(tmp_path)
    _fit(cli, tmp_path, events, '[lambda]\ndist = "uniform"\nlow = -100.0\nhigh = 100.0\n',
         (GRB, GRB_DATA), "--intrinsic", "hierarchical").error(
        2, f"'intrinsic.classes.{GRB_DATA}'", "no class")
    assert_unchanged(before, tmp_path)
    assert not (tmp_path / "fit").exists()


def test_fixed_tau_is_refused_up_front(cli, tmp_path, events):
    """[intrinsic.tau] SOURCE = 0.5 (a fixed prior): refused with the file and the key."""
    _fit(cli, tmp_path, events, f'[intrinsic]\nmode = "per-source"\n[intrinsic.tau]\n'
         f'{GRB} = 0.5\n').error(2, "myprior.toml", f"'intrinsic.tau.{GRB}'")
    assert not (tmp_path / "fit").exists()


@pytest.mark.parametrize("value", ['"quasar"', "5", '["grb"]'])
def test_card_with_bad_class(cli, tmp_path, value):
    """A source card whose class is not agn_flare, grb or pulsar: one line naming the card and
    the key 'class'; nothing written."""
    text = (REPO / "models" / "sources" / f"{GRB}.toml").read_text()
    assert 'class = "grb"' in text
    card = tmp_path / "mycard.toml"
    card.write_text(text.replace('class = "grb"', f"class = {value}", 1))
    before = snapshot(tmp_path)
    cli("simulate", "--source", card, "--model", "JP", "--lag", "0", "--out",
        tmp_path / "sim.csv").error(2, "mycard.toml", "'class'", "agn_flare")
    assert_unchanged(before, tmp_path)
    assert not (tmp_path / "sim.csv").exists()
