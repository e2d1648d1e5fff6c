"""Source-intrinsic lags in the simulator (``simulate(..., intrinsic_lag=τ)``, issue 14).

The physics reference is written out here with numpy, not taken from the package:
Δt_int(E) = (1+z) τ ((E(1+z))^I − (E_ref(1+z))^I) (PHYSICS.md, "Source-intrinsic lags").
The statistical checks state their seed and use a 4-standard-error band: each fails for 6e-5
of seeds (two-sided normal tail) when the simulator is right.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from bayeslag.cli import main
from bayeslag.events import read_events
from bayeslag.physics import intrinsic_mu
from bayeslag.simulate import simulate
from bayeslag.sources import load_source
from bayeslag.sources.spectra import PowerLaw
from bayeslag.sources.templates import GaussianPulses

from conftest import GRB

Z_MAX = 4.0  # |z| < 4: false-failure rate 6e-5 per check

# A background-free source with one narrow pulse (σ = 10 ms at t = 0) at z = 1, spectrum E^-1
# on 1-10 TeV and E_ref = 2 TeV (so the delay changes sign inside the window). The window
# [-1, 3] s holds the pulse at every energy with ≥ 0.7 s (70 σ) to spare for the lags below,
# so the truncation of the pulse is below 1e-300.
PULSE_T0, PULSE_SIGMA = 0.0, 0.01
PULSE = dataclasses.replace(
    load_source(GRB), name="narrow_pulse", aliases=(), redshift=1.0, t_min=-1.0, t_max=3.0,
    e_min=1.0, e_max=10.0, e_ref=2.0, num_events=20_000, backgrounds=(),
    template=GaussianPulses(means=(PULSE_T0,), sigmas=(PULSE_SIGMA,), amplitudes=(1.0,)),
    spectrum=PowerLaw(index=1.0, e_min=1.0, e_max=10.0))


def hand_intrinsic_delay(energy, tau, z, order, e_ref):
    """(1+z) τ ((E(1+z))^I − (E_ref(1+z))^I) [s], written out (PHYSICS.md)."""
    s = 1.0 + z
    return s * tau * ((np.asarray(energy) * s) ** order - (e_ref * s) ** order)


def _same_events(a, b):
    for name in ("time", "energy", "mask", "component"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


# ----------------------------------------------------------------------------------------------
# τ = 0 changes nothing


def test_zero_intrinsic_lag_is_bit_identical():
    """τ = 0 (and −0.0) gives the arrays and the description of a call without the keyword."""
    plain = simulate(7, GRB, "JP", 34.6, num_realizations=3)
    for zero in (0.0, -0.0, 0):
        b = simulate(7, GRB, "JP", 34.6, num_realizations=3, intrinsic_lag=zero)
        _same_events(plain, b)
        assert b.description == plain.description and "intrinsic" not in b.description
        assert b.intrinsic_lag == 0.0 and math.copysign(1.0, b.intrinsic_lag) == 1.0
    assert plain.intrinsic_lag == 0.0


# ----------------------------------------------------------------------------------------------
# the physics: an independent check of the delay on a narrow pulse


@pytest.mark.parametrize(("model", "order", "tau", "seed"), [
    (None, 1, 0.05, 20260101),    # no dispersion: a pure intrinsic lag, I = 1
    ("JP2", 2, 0.003, 20260102),  # λ = 0 with an order-2 card: τ in s/TeV², I = 2
])
def test_mean_arrival_shift_is_the_intrinsic_delay(model, order, tau, seed):
    """In the band 4.5-5.5 TeV the mean of t − Δt_int(E) (hand formula per photon) is the
    pulse centre, within 4 standard errors σ/√n (n ≈ 1700; seed in the parameters).

    A wrong power of (1+z) would move it by ≥ 0.1 s, ≥ 4000 standard errors (SE ≈ 2.4e-4 s).
    """
    z = PULSE.redshift
    b = simulate(seed, PULSE, model, 0.0, intrinsic_lag=tau)
    assert b.intrinsic_lag == tau and b.order == order and b.lam == 0.0
    t, e = b.time[0], b.energy[0]
    band = (e > 4.5) & (e < 5.5)
    n = int(band.sum())
    assert n > 1000
    residual = t[band] - hand_intrinsic_delay(e[band], tau, z, order, PULSE.e_ref)
    se = PULSE_SIGMA / math.sqrt(n)
    assert abs(residual.mean() - PULSE_T0) < Z_MAX * se, (residual.mean(), se)
    # the shift is really there: the band's mean time is far from the pulse centre
    assert abs(t[band].mean() - PULSE_T0) > 100 * se
    # and every photon sits on the delayed pulse (|t − Δt_int − t0| < 6.5 σ for n = 2e4)
    all_res = t - hand_intrinsic_delay(e, tau, z, order, PULSE.e_ref)
    assert np.abs(all_res - PULSE_T0).max() < 6.5 * PULSE_SIGMA


# ----------------------------------------------------------------------------------------------
# bookkeeping: λ with τ is λ + μ_int/κ_* alone


@pytest.mark.parametrize("tau", [2.0, -3.0])
def test_lambda_plus_tau_is_a_shifted_lambda(tau):
    """simulate(λ, τ) is, bit for bit, simulate(λ + μ_int/κ_*) with the same seed; μ_int =
    (1+z)^(I+1) τ for I = 1 by hand agrees with bayeslag.physics.intrinsic_mu."""
    lam = 34.6
    with_tau = simulate(11, GRB, "JP", lam, num_realizations=3, intrinsic_lag=tau)
    z = load_source(GRB).redshift
    mu_int = float(intrinsic_mu(tau, z, 1))
    assert mu_int == pytest.approx((1.0 + z) ** 2 * tau, rel=1e-15)
    shifted = simulate(11, GRB, "JP", lam + mu_int / with_tau.kappa, num_realizations=3)
    _same_events(with_tau, shifted)
    plain = simulate(11, GRB, "JP", lam, num_realizations=3)
    assert not np.array_equal(with_tau.time, plain.time)
    assert (with_tau.lam, with_tau.intrinsic_lag) == (lam, tau)
    assert f"intrinsic lag tau = {tau:g} s/TeV^1 in the source frame" in with_tau.description
    assert with_tau.event_list(0).meta.notes[0] == with_tau.description


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1", True, None])
def test_bad_intrinsic_lag(bad):
    with pytest.raises(ValueError, match="intrinsic_lag must be a finite number"):
        simulate(1, GRB, "JP", 0.0, intrinsic_lag=bad)


def test_intrinsic_lag_beyond_the_window():
    """A τ that moves the signal out of the window is refused, naming τ."""
    with pytest.raises(ValueError, match="intrinsic lag tau = 1e\\+06"):
        simulate(1, GRB, "JP", 0.0, intrinsic_lag=1e6)


# ----------------------------------------------------------------------------------------------
# the CLI option


def _cli(capsys, *argv):
    capsys.readouterr()
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def _sim(tmp_path, name, *extra):
    return ["simulate", "--source", GRB, "--model", "JP", "--lag", "0", "--seed", "5",
            "--out", str(tmp_path / name), "--json", *extra]


def test_cli_intrinsic_lag_both_forms(tmp_path, capsys):
    """``TAU`` and ``SOURCE=TAU`` (name or alias) write the events of simulate(..., τ), with τ
    in the file's notes and in the JSON; SOURCE=TAU overrides TAU."""
    ref = simulate(5, GRB, "JP", 0.0, intrinsic_lag=2.5).event_list(0)
    for name, extra in [("a.csv", ["--intrinsic-lag", "2.5"]),
                        ("b.csv", ["--intrinsic-lag", f"{GRB}=2.5"]),
                        ("c.csv", ["--intrinsic-lag", "GRB 090510=2.5"]),
                        ("d.csv", ["--intrinsic-lag", "-7", "--intrinsic-lag", f"{GRB}=2.5"])]:
        status, out, err = _cli(capsys, *_sim(tmp_path, name, *extra))
        assert status == 0, err
        doc = json.loads(out)
        assert doc["intrinsic_lag"] == 2.5 and doc["lambda"] == 0.0
        ev = read_events(tmp_path / name)
        np.testing.assert_array_equal(ev.time, ref.time)
        np.testing.assert_array_equal(ev.energy, ref.energy)
        assert any("intrinsic lag tau = 2.5 s/TeV^1 in the source frame" in n
                   for n in ev.meta.notes), ev.meta.notes
    # without the option the JSON has no new key (older outputs unchanged)
    status, out, _ = _cli(capsys, *_sim(tmp_path, "e.csv"))
    assert status == 0 and "intrinsic_lag" not in json.loads(out)


@pytest.mark.parametrize(("value", "words"), [
    (["nan"], ["--intrinsic-lag", "finite"]),
    (["inf"], ["--intrinsic-lag", "finite"]),
    (["soon"], ["--intrinsic-lag", "number"]),
    (["nosuch=1"], ["--intrinsic-lag", "nosuch", GRB]),
    ([f"{GRB}=nan"], ["--intrinsic-lag", "finite"]),
    (["1", "2"], ["--intrinsic-lag", "two values"]),
    ([f"{GRB}=1", "GRB090510=2"], ["--intrinsic-lag", "twice"]),
    (["1e6"], ["window", "intrinsic lag"]),
])
def test_cli_intrinsic_lag_errors(tmp_path, capsys, value, words):
    extra = [a for v in value for a in ("--intrinsic-lag", v)]
    status, _out, err = _cli(capsys, *_sim(tmp_path, "x.csv", *extra))
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert status == 2 and len(lines) == 1, err
    for w in words:
        assert w.lower() in lines[0].lower(), lines[0]
    assert not (tmp_path / "x.csv").exists()
