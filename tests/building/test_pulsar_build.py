"""``source build-pulsar``: folding real-time photon lists into a pulsar card (issue 17.3).

Synthetic photons with *absolute* times are made from known phases: barycentric TDB times
solving the card's spin-down phase equation for each phase (Newton, to 1e-9 turns), and for the
topocentric case the observatory (TT) times whose barycentred value is that time (astropy's
light travel time, iterated to 1e-9 s). Folding must give the phases back; the pulse fit,
off-pulse background and spectrum must recover the injected values within their errors; the
Roemer delay over a year must have the amplitude AU/c · cos β (499.005 s, the IAU AU); local
times without barycentring must be refused or wash the pulse out. Seeds are fixed (2026); the
statistical checks are at 4σ (false-failure rate ~6e-5 each).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bayeslag.building.pulsar import (
    PulsarBuildConfig,
    build_pulsar_source,
    light_travel_time_s,
    seconds_since_epoch,
    write_pulsar_build,
)
from bayeslag.building.selection import BuildError
from bayeslag.events import EventList, EventMeta
from bayeslag.sources import load_file, load_source
from bayeslag.sources.pulsar import SECONDS_PER_DAY, Ephemeris, fold

CRAB = load_source("crab_magic")
EPH = CRAB.pulsar.ephemeris
EPOCH_MJD = EPH.epoch / SECONDS_PER_DAY
#: H.E.S.S. (the DL3 DR1 headers' GEOLON/GEOLAT/ALTITUDE) and the Crab's direction.
HESS_SITE = (16.5002222222222, -23.2717777777778, 1835.0)
CRAB_RA, CRAB_DEC = 83.6331, 22.0145
HESS_MJDREF = 51910.0 + 0.000742870370370241  # TT
PULSE_PHASE, PULSE_SIGMA = 0.3985, 0.0125


def _times_for_phases(phases: np.ndarray, rng: np.random.Generator, days: float = 20.0
                      ) -> np.ndarray:
    """TDB seconds since the epoch whose folded phase is ``phases`` (random turns, Newton)."""
    eph0 = Ephemeris(EPH.frequency, EPH.frequency_derivative,
                     EPH.frequency_second_derivative, 0.0)
    t = rng.uniform(5.0, 5.0 + days, phases.size) * SECONDS_PER_DAY
    for _ in range(4):
        d = (phases - fold(t, eph0) + 0.5) % 1.0 - 0.5
        nu = EPH.frequency + EPH.frequency_derivative * t
        t = t + d / nu
    assert np.max(np.abs((fold(t, eph0) - phases + 0.5) % 1.0 - 0.5)) < 1e-8
    return t


def _sample(rng: np.random.Generator, n_sig: int = 4000, n_bg: int = 40_000):
    """Phases and energies: a Gaussian pulse (index 2.9) on a flat background (index 2.6)."""
    def power_law(n, index, lo=0.1, hi=7.0):
        u = rng.uniform(size=n)
        a = 1.0 - index
        return (lo ** a + u * (hi ** a - lo ** a)) ** (1.0 / a)

    phi = np.concatenate([(rng.normal(PULSE_PHASE, PULSE_SIGMA, n_sig)) % 1.0,
                          rng.uniform(size=n_bg)])
    energy = np.concatenate([power_law(n_sig, 2.9), power_law(n_bg, 2.6)])
    is_signal = np.arange(phi.size) < n_sig
    return phi, energy, is_signal


def _barycentric_list(t_since_epoch: np.ndarray, energy: np.ndarray) -> EventList:
    return EventList(time=t_since_epoch, energy=energy,
                     meta=EventMeta(source="crab", mjdref=EPOCH_MJD, timesys="TDB",
                                    ra_obj=CRAB_RA, dec_obj=CRAB_DEC, origin="synthetic"))


def _topocentric_list(t_since_epoch: np.ndarray, energy: np.ndarray, direct: bool = False
                      ) -> EventList:
    """Observatory TT times (s since the H.E.S.S. MJDREF) that barycentre to the given ones.

    ``direct``: astropy's light travel time itself at every time; else the library's
    interpolation of it (checked against the direct one in
    :func:`test_interpolated_light_travel_time_matches_astropy`).
    """
    from astropy import units as u
    from astropy.coordinates import EarthLocation, SkyCoord
    from astropy.time import Time, TimeDelta

    loc = EarthLocation.from_geodetic(*(HESS_SITE[0] * u.deg, HESS_SITE[1] * u.deg,
                                        HESS_SITE[2] * u.m))
    coord = SkyCoord(CRAB_RA * u.deg, CRAB_DEC * u.deg)
    t_bary = Time(math.floor(EPOCH_MJD), EPOCH_MJD % 1, format="mjd", scale="tdb") + TimeDelta(
        t_since_epoch, format="sec")
    t = Time(t_bary, location=loc)
    for _ in range(4):  # t_topo = t_bary − ltt(t_topo); d ltt/dt ≤ 1e-4
        ltt = (Time(t, location=loc).light_travel_time(coord, kind="barycentric")
               if direct else TimeDelta(light_travel_time_s(Time(t, location=loc), coord),
                                        format="sec"))
        t = Time(t_bary - ltt, location=loc)
    ref = Time(51910, HESS_MJDREF - 51910, format="mjd", scale="tt")
    secs = (t.tt - ref).to_value(u.s)
    return EventList(time=secs, energy=energy,
                     meta=EventMeta(source="crab", mjdref=HESS_MJDREF, timesys="TT",
                                    ra_obj=CRAB_RA, dec_obj=CRAB_DEC, origin="synthetic"))


def _config(**kw):
    base = dict(name="crab_built", ephemeris_card=CRAB, template_band=(0.1, 0.4),
                fit_band=(0.4, 7.0))
    return PulsarBuildConfig(**{**base, **kw})


def test_barycentric_times_fold_back_to_their_phases():
    rng = np.random.default_rng(2026)
    phi = rng.uniform(size=500)
    t = _times_for_phases(phi, rng)
    dt, notes = seconds_since_epoch(_barycentric_list(t, np.ones_like(t)), EPOCH_MJD,
                                    barycentre=False)
    got = fold(dt, Ephemeris(EPH.frequency, EPH.frequency_derivative,
                             EPH.frequency_second_derivative, 0.0))
    # astropy's two-double Time: ~1e-11 s of 2e6 s; 30 Hz → ~1e-9 turns
    assert np.max(np.abs((got - phi + 0.5) % 1.0 - 0.5)) < 1e-7
    assert any("taken as barycentric" in n for n in notes)


def test_roemer_delay_amplitude_is_au_over_c():
    """Over a year the light travel time to the barycentre swings by ±AU/c · cos β."""
    from astropy import units as u
    from astropy.coordinates import GeocentricTrueEcliptic, SkyCoord

    days = np.linspace(0.0, 365.25, 400)
    ev = EventList(time=days * SECONDS_PER_DAY, energy=np.ones_like(days),
                   meta=EventMeta(mjdref=EPOCH_MJD, timesys="TDB", ra_obj=CRAB_RA,
                                  dec_obj=CRAB_DEC))
    dt_bary, _ = seconds_since_epoch(ev, EPOCH_MJD, barycentre=True, site=HESS_SITE)
    ltt = dt_bary - days * SECONDS_PER_DAY
    beta = SkyCoord(CRAB_RA * u.deg, CRAB_DEC * u.deg).transform_to(
        GeocentricTrueEcliptic()).lat.rad
    amplitude = 0.5 * (ltt.max() - ltt.min())
    expect = 499.00478 * math.cos(beta)  # AU/c [s] (IAU 2012 AU)
    # the orbit's eccentricity (0.0167) and the Sun's offset from the barycentre (~2.5 s)
    assert amplitude == pytest.approx(expect, rel=0.025)


def test_interpolated_light_travel_time_matches_astropy():
    """The cubic through nodes every 300 s against astropy's own value at each time."""
    from astropy import units as u
    from astropy.coordinates import EarthLocation, SkyCoord
    from astropy.time import Time, TimeDelta

    rng = np.random.default_rng(2026)
    loc = EarthLocation.from_geodetic(HESS_SITE[0] * u.deg, HESS_SITE[1] * u.deg,
                                      HESS_SITE[2] * u.m)
    # three nights of 6 h each, two days apart (gaps between the node runs)
    secs = np.concatenate([n * 2 * SECONDS_PER_DAY + rng.uniform(0, 6 * 3600, 400)
                           for n in range(3)])
    t = Time(56010, 0.8, format="mjd", scale="tt", location=loc) + TimeDelta(secs, format="sec")
    coord = SkyCoord(CRAB_RA * u.deg, CRAB_DEC * u.deg)
    fast = light_travel_time_s(t, coord)
    direct = t.light_travel_time(coord, kind="barycentric").to_value(u.s)
    assert np.max(np.abs(fast - direct)) < 1e-9  # bound ≈ 1e-10 s (module doc)


def test_topocentric_times_are_barycentred_back():
    rng = np.random.default_rng(2026)
    phi = rng.uniform(size=300)
    t = _times_for_phases(phi, rng)
    ev = _topocentric_list(t, np.ones_like(t), direct=True)
    dt, notes = seconds_since_epoch(ev, EPOCH_MJD, barycentre=True, site=HESS_SITE)
    eph0 = Ephemeris(EPH.frequency, EPH.frequency_derivative, EPH.frequency_second_derivative)
    # TIME is float64 seconds since MJDREF 2001 (~3.5e8 s here: an ulp of 6e-8 s, 1.8e-6
    # turns at 29.7 Hz), as in real DL3 files; 1e-5 turns is 0.3 µs, 1/1000 of the P2 width
    assert np.max(np.abs((fold(dt, eph0) - phi + 0.5) % 1.0 - 0.5)) < 1e-5
    assert any("barycentred with astropy" in n for n in notes)
    # without barycentring the same times are off by hundreds of seconds
    dt_raw, _ = seconds_since_epoch(ev, EPOCH_MJD, barycentre=False)
    assert np.min(np.abs(dt_raw - t)) > 10.0


@pytest.mark.slow
def test_build_recovers_pulse_background_and_spectrum(tmp_path):
    rng = np.random.default_rng(2026)
    phi, energy, is_signal = _sample(rng)
    t = _times_for_phases(phi, rng, days=3.0)  # the Roemer delay moves by ~26 s = 800 turns
    ev = _topocentric_list(t, energy)
    res = build_pulsar_source(ev, _config(barycentre=True, site=HESS_SITE),
                              command=["source", "build-pulsar"])
    p = res.pulse
    assert abs(p["phase"] - PULSE_PHASE) < 4 * p["phase_error"]
    assert abs(p["sigma"] - PULSE_SIGMA) < 4 * p["sigma_error"]
    # the truth: the fraction of the window's fit-band events that are background
    lo, hi = CRAB.pulsar.phase_min, CRAB.pulsar.phase_max
    win = (phi >= lo) & (phi < hi) & (energy >= 0.4) & (energy <= 7.0)
    true_bg = float(np.mean(~is_signal[win]))
    assert abs(res.background_fraction - true_bg) < 4 * res.background_fraction_err
    assert res.counts["num_fit_window"] == int(win.sum())
    assert abs(res.spectrum.index - 2.9) < 4 * res.spectrum.index_err
    assert abs(res.background_spectrum.index - 2.6) < 4 * res.background_spectrum.index_err
    # the folded events: pulse times φ/ν of exactly the window's fit-band events
    tau = np.sort(res.fit_events.time)
    assert np.allclose(tau, np.sort(phi[win]) / EPH.frequency, rtol=0, atol=1e-5 / 29.7)
    # the card loads back as a pulsar card with the fitted pulse
    paths = write_pulsar_build(res, tmp_path / "crab.toml", tmp_path / "crab.csv")
    card = load_file(paths[0])
    assert card.pulsar is not None and card.num_events == int(win.sum())
    assert card.pulsar.phases == (pytest.approx(p["phase"]),)
    assert card.pulsar.ephemeris == EPH
    assert card.redshift == CRAB.redshift  # z_eff = H0 d/c at the reference H0
    assert json.loads(card.provenance)["barycentre"] is True


def test_local_times_folded_without_barycentring_lose_the_pulse():
    rng = np.random.default_rng(2026)
    phi, energy, is_signal = _sample(rng, n_sig=2000, n_bg=2000)
    ev = _topocentric_list(_times_for_phases(phi, rng, days=3.0), energy)
    dt, _ = seconds_since_epoch(ev, EPOCH_MJD, barycentre=False)
    got = fold(dt, Ephemeris(EPH.frequency, EPH.frequency_derivative,
                             EPH.frequency_second_derivative))
    near = np.abs((got[is_signal] - PULSE_PHASE + 0.5) % 1.0 - 0.5) < 3 * PULSE_SIGMA
    assert near.mean() < 0.2  # 0.997 when barycentred; 0.075 for uniform phases


@pytest.mark.parametrize(("kw", "field", "text"), [
    (dict(barycentre=True), "site", "observatory's position"),
    (dict(barycentre=True, site=(16.5, -123.0, 1835.0)), "site", "latitude"),
])
def test_bad_barycentring_input_names_the_field(kw, field, text):
    ev = _barycentric_list(np.arange(100.0), np.ones(100))
    with pytest.raises(BuildError, match=text) as info:
        build_pulsar_source(ev, _config(**kw))
    assert info.value.field == field


def test_list_without_absolute_times_is_refused():
    ev = EventList(time=np.arange(100.0), energy=np.ones(100))
    with pytest.raises(BuildError, match="MJDREF") as info:
        build_pulsar_source(ev, _config())
    assert info.value.field == "events"


def test_non_pulsar_ephemeris_card_is_refused():
    with pytest.raises(BuildError, match="not a pulsar card"):
        _config(ephemeris_card=load_source("grb090510"))


def _write_dl3(path, ev: EventList, timeref: str | None, site=HESS_SITE) -> None:
    """A minimal GADF EVENTS file (TIME s since MJDREF, ENERGY TeV, RA/DEC deg)."""
    from astropy.io import fits

    cols = [fits.Column("TIME", "D", "s", array=ev.time),
            fits.Column("ENERGY", "D", "TeV", array=ev.energy),
            fits.Column("RA", "D", "deg", array=np.full(len(ev), CRAB_RA)),
            fits.Column("DEC", "D", "deg", array=np.full(len(ev), CRAB_DEC))]
    hdu = fits.BinTableHDU.from_columns(cols, name="EVENTS")
    h = hdu.header
    h["HDUCLASS"], h["HDUCLAS1"] = "GADF", "EVENTS"
    mjdref = ev.meta.mjdref
    h["MJDREFI"], h["MJDREFF"] = math.floor(mjdref), mjdref - math.floor(mjdref)
    h["TIMESYS"], h["TIMEUNIT"] = ev.meta.timesys, "s"
    if timeref is not None:
        h["TIMEREF"] = timeref
    h["RA_OBJ"], h["DEC_OBJ"], h["OBJECT"] = CRAB_RA, CRAB_DEC, "Crab pulsar"
    h["TSTART"], h["TSTOP"] = float(ev.time.min()), float(ev.time.max())
    if site is not None:
        h["GEOLON"], h["GEOLAT"], h["ALTITUDE"] = site
    fits.HDUList([fits.PrimaryHDU(), hdu]).writeto(path)


@pytest.mark.slow
def test_cli_build_pulsar_then_limits(tmp_path, capsys):
    """The command reads the site from the header, barycentres, and `limits` runs on it."""
    from bayeslag.cli.main import main

    rng = np.random.default_rng(7)
    phi, energy, _ = _sample(rng, n_sig=3000, n_bg=20_000)
    ev = _topocentric_list(_times_for_phases(phi, rng, days=3.0), energy)
    _write_dl3(tmp_path / "run.fits", ev, "LOCAL")
    common = ["source", "build-pulsar", "--events", str(tmp_path / "run.fits"),
              "--ephemeris", "crab_magic", "--name", "crab_built", "--template-band",
              "0.1:0.4", "--fit-band", "0.4:7", "--out", str(tmp_path / "c.toml"),
              "--events-out", str(tmp_path / "e.csv")]
    assert main(common) == 2  # TIMEREF = LOCAL and no --barycentre
    err = capsys.readouterr().err
    assert "not barycentric" in err and "--barycentre" in err
    assert not (tmp_path / "c.toml").exists()
    assert main([*common, "--barycentre", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert abs(out["pulse"]["phase"] - PULSE_PHASE) < 4 * out["pulse"]["phase_error"]
    assert any("barycentred with astropy" in n for n in out["notes"])
    assert main(["limits", "--events", str(tmp_path / "e.csv"), "--source",
                 str(tmp_path / "c.toml"), "--model", "JP,CInd", "--json"]) == 0
    lim = json.loads(capsys.readouterr().out)
    jp, cind = lim
    assert jp["Lambda_limit_subluminal_GeV"] is not None
    # CInd has k₁ = 0: no first-order constraint from a pulsar, and it says so
    assert cind["Lambda_limit_subluminal_GeV"] is None
    assert cind["Lambda_limit_superluminal_GeV"] is None
    assert any("no first-order constraint" in n for n in cind["notes"])


def test_cli_refuses_unknown_timeref_without_a_flag(tmp_path, capsys):
    from bayeslag.cli.main import main

    rng = np.random.default_rng(3)
    phi, energy, _ = _sample(rng, n_sig=200, n_bg=200)
    ev = _barycentric_list(_times_for_phases(phi, rng), energy)
    _write_dl3(tmp_path / "run.fits", ev, None, site=None)
    args = ["source", "build-pulsar", "--events", str(tmp_path / "run.fits"), "--ephemeris",
            "crab_magic", "--name", "x", "--template-band", "0.1:0.4", "--fit-band", "0.4:7",
            "--out", str(tmp_path / "c.toml")]
    assert main(args) == 2
    assert "no TIMEREF" in capsys.readouterr().err
    assert main([*args, "--barycentre"]) == 2
    assert "GEOLON" in capsys.readouterr().err
    assert main([*args, "--barycentric"]) == 0
    capsys.readouterr()
    assert main(["source", "build-pulsar", "--events", str(tmp_path / "run.fits"),
                 "--ephemeris", "grb090510", "--name", "x", "--template-band", "0.1:0.4",
                 "--fit-band", "0.4:7", "--out", str(tmp_path / "d.toml")]) == 2
    assert "not a pulsar card" in capsys.readouterr().err


def test_touching_bands_give_the_shared_edge_to_the_fit_band_only():
    """Photons exactly on the shared edge of touching bands go to the fit band, as
    ``split_bands`` does for flares: no photon is counted in both bands."""
    rng = np.random.default_rng(2026)
    phi, energy, _ = _sample(rng, n_sig=2000, n_bg=4000)
    energy[:50] = 0.4
    res = build_pulsar_source(_barycentric_list(_times_for_phases(phi, rng), energy),
                              _config())
    c = res.counts
    assert c["num_template_band"] + c["num_fit_band"] == c["num_read"]
    assert c["num_fit_band"] == int(np.count_nonzero(energy >= 0.4))


def test_cli_barycentric_overrides_the_writers_assumed_local_timeref(tmp_path, capsys):
    """bayeslag's own FITS writer assumes TIMEREF = 'LOCAL'; a list of barycentric times it
    wrote is refused without a flag and folded with --barycentric, which the output notes."""
    from bayeslag.cli.main import main
    from bayeslag.events import write_events

    rng = np.random.default_rng(3)
    phi, energy, _ = _sample(rng, n_sig=200, n_bg=200)
    path = write_events(_barycentric_list(_times_for_phases(phi, rng), energy),
                        tmp_path / "bary.fits")
    args = ["source", "build-pulsar", "--events", str(path), "--ephemeris", "crab_magic",
            "--name", "x", "--template-band", "0.1:0.4", "--fit-band", "0.4:7",
            "--out", str(tmp_path / "c.toml"), "--json"]
    assert main(args) == 2
    assert "TIMEREF = 'LOCAL'" in capsys.readouterr().err
    assert main([*args, "--barycentric"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "overridden by --barycentric" in out["notes"][0]
