"""`bayeslag source build` library: selection, spectra, background, card writer, pipeline.

Reference values come from independent routes: numpy masks and astropy SkyCoord separations for
the selections, scipy brentq on the power-law score for the index MLE, the analytic Fisher
information for its error, tomllib for the TOML writer, the card parser for the cards.
"""

from __future__ import annotations

import math
import tomllib

import astropy.units as u
import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
from astropy.coordinates import SkyCoord

from bayeslag.building.background import (
    annulus_background,
    off_pulse_background,
    reflected_background,
    reflected_regions,
)
from bayeslag.building.cardio import card_dict, card_toml, toml_string, write_card
from bayeslag.building.pipeline import BuildConfig, build_source, write_build
from bayeslag.building.selection import BuildError, check_bands, read_source_events, split_bands
from bayeslag.building.spectra import fit_spectrum
from bayeslag.events import (
    EventList,
    EventMeta,
    Selection,
    SelectionError,
    apply_selection,
    lat_psf_radius_deg,
    read_events,
)
from bayeslag.sources import load_file
from bayeslag.sources.templates import Tabulated

GRB_T0 = 263607781.971
GRB_RA, GRB_DEC = 333.553, -26.5975
PKS_RA, PKS_DEC = 329.71666666667, -30.225555555556


def _sky(rng, n, ra0, dec0, radius_deg):
    """n directions uniform on the cap of ``radius_deg`` around (ra0, dec0)."""
    cos_r = math.cos(math.radians(radius_deg))
    cos_t = rng.uniform(cos_r, 1.0, n)
    theta = np.degrees(np.arccos(cos_t))
    pa = rng.uniform(0.0, 360.0, n)
    c = SkyCoord(ra0 * u.deg, dec0 * u.deg).directional_offset_by(pa * u.deg, theta * u.deg)
    return c.ra.deg, c.dec.deg


def _simulated(seed=1, n=4000, t_span=(1000.0, 1100.0), radius=8.0):
    rng = np.random.default_rng(seed)
    ra, dec = _sky(rng, n, GRB_RA, GRB_DEC, radius)
    return EventList(time=rng.uniform(*t_span, n), energy=1e-4 * (1 + rng.pareto(1.2, n)),
                     ra=ra, dec=dec, meta=EventMeta(source="sim", origin="simulated"))


# ----------------------------------------------------------------------------------------------
# selection


def test_lat_psf_radius_values():
    e = np.array([1e-4, 1e-3, 1e-2, 1.0])
    r68 = lat_psf_radius_deg(e, k=1.0, r_max_deg=180.0)
    expected = np.hypot(5.0 * (e / 1e-4) ** -0.8, 0.1)
    np.testing.assert_allclose(r68, expected, rtol=1e-14)
    assert abs(r68[0] - 5.0) < 0.01 and abs(r68[1] - 0.8) < 0.01 and r68[3] < 0.101
    assert lat_psf_radius_deg(1e-4) == pytest.approx(5.0)  # capped at r_max (K·5° = 8°)
    with pytest.raises(SelectionError, match="positive"):
        lat_psf_radius_deg(1e-3, k=-1.0)


def test_apply_selection_counts_and_shift():
    ev = _simulated()
    sel = Selection(ra_deg=GRB_RA, dec_deg=GRB_DEC, on_psf_k=1.6, reference_s=1040.0,
                    t_window=(-10.0, 30.0), e_range_tev=(2e-4, 1e-2))
    out, reports = apply_selection(ev, sel)
    sep = SkyCoord(ev.ra * u.deg, ev.dec * u.deg).separation(
        SkyCoord(GRB_RA * u.deg, GRB_DEC * u.deg)).deg
    t_ok = (ev.time - 1040.0 >= -10) & (ev.time - 1040.0 <= 30)
    e_ok = (ev.energy >= 2e-4) & (ev.energy <= 1e-2)
    r = np.minimum(5.0, 1.6 * np.hypot(5.0 * (ev.energy / 1e-4) ** -0.8, 0.1))
    keep = t_ok & e_ok & (sep <= r)
    assert out.num_events == int(keep.sum())
    assert [rep.num_kept for rep in reports] == [int(t_ok.sum()), int((t_ok & e_ok).sum()),
                                                 int(keep.sum())]
    assert all(rep.num_before == rep.num_kept + rep.num_dropped for rep in reports)
    np.testing.assert_array_equal(np.sort(out.time), np.sort(ev.time[keep] - 1040.0))
    assert out.meta.timeref_s == 1040.0
    assert (out.meta.ra_obj, out.meta.dec_obj) == (GRB_RA, GRB_DEC)


def test_selection_errors():
    ev = _simulated()
    with pytest.raises(SelectionError, match=r"reference time 5000.0 s .* outside .*1000"):
        apply_selection(ev, Selection(reference_s=5000.0, t_window=(0, 1)))
    with pytest.raises(SelectionError, match="no events in the time window") as info:
        apply_selection(ev, Selection(reference_s=1001.0, t_window=(200.0, 300.0)))
    assert info.value.field == "t_window"
    with pytest.raises(SelectionError, match="no events in the energy range"):
        apply_selection(ev, Selection(e_range_tev=(10.0, 20.0)))
    bare = EventList(time=ev.time, energy=ev.energy)
    with pytest.raises(SelectionError, match="no RA/DEC") as info:
        apply_selection(bare, Selection(ra_deg=1.0, dec_deg=2.0, on_radius_deg=1.0))
    assert info.value.field == "on_radius_deg"
    with pytest.raises(SelectionError, match="not both"):
        Selection(on_radius_deg=1.0, on_psf_k=1.6)
    with pytest.raises(SelectionError, match=r"t_window: low 5\.0 must be below high 1\.0"):
        Selection(t_window=(5.0, 1.0))
    with pytest.raises(SelectionError, match="no ON-region centre"):
        apply_selection(ev, Selection(on_radius_deg=1.0))


def test_bands():
    with pytest.raises(BuildError, match=r"template_band 0.1:1.0 TeV overlaps fit_band") as info:
        check_bands((0.1, 1.0), (0.5, 5.0))
    assert info.value.field == "template_band"
    assert check_bands((0.1, 1.0), (0.5, 5.0), keep_template_band=True) == ((0.1, 1.0),
                                                                            (0.5, 5.0))
    assert check_bands((0.1, 0.5), (0.5, 5.0)) == ((0.1, 0.5), (0.5, 5.0))  # touching is fine
    ev = EventList(time=np.arange(8.0), energy=np.array([0.1, 0.2, 0.3, 0.5, 0.5, 1, 2, 3]))
    tmpl, fit, reps = split_bands(ev, (0.1, 0.5), (0.5, 5.0), min_template=3, min_fit=3)
    assert tmpl.num_events == 3 and fit.num_events == 5  # the shared edge 0.5 goes to the fit
    assert [r.selection for r in reps] == ["template_band", "fit_band"]
    with pytest.raises(BuildError, match=r"fit_band 4.0:5.0 TeV holds 0 selected events"):
        split_bands(ev, (0.1, 0.5), (4.0, 5.0), min_template=3)


def test_grb090510_facts(data_dir):
    path = data_dir / "fermi-lat-grbs" / "GRB090510_LAT_photons.csv"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    ev = read_source_events([path], time_unit="s", energy_unit="MeV",
                            direction_unit="deg").events
    out, reports = apply_selection(ev, Selection(ra_deg=GRB_RA, dec_deg=GRB_DEC,
                                                 on_radius_deg=1.0, reference_s=GRB_T0,
                                                 t_window=(-1.0, 5.0), e_range_tev=(1e-4, 1.0)))
    assert out.num_events == 69  # the data README: 69 photons > 100 MeV within 1°, [-1, 5] s
    i = int(np.argmax(out.energy))
    assert out.energy[i] * 1e6 == pytest.approx(29.9e3, abs=50)  # 29.9 GeV
    assert out.time[i] == pytest.approx(0.828, abs=5e-4)  # at T0 + 0.828 s
    assert [r.num_kept for r in reports] == [137, 137, 69]


def test_dl3_on_region_counts(hess_dir):
    paths = sorted(hess_dir.glob("hess_dl3_dr1_obs_id_*.fits.gz"))
    src = read_source_events(paths)
    assert src.dl3 and len(src.paths) == len(paths)
    out, _ = apply_selection(src.events, Selection(ra_deg=PKS_RA, dec_deg=PKS_DEC,
                                                   on_radius_deg=0.11))
    sep = SkyCoord(src.events.ra * u.deg, src.events.dec * u.deg).separation(
        SkyCoord(PKS_RA * u.deg, PKS_DEC * u.deg)).deg
    assert out.num_events == int(np.count_nonzero(sep <= 0.11))


# ----------------------------------------------------------------------------------------------
# spectra


def _pl_score_mle(e, lo, hi):
    """The power-law index MLE on [lo, hi]: root of the score −Σ ln E − N d ln Z/dγ."""
    def log_z(g):
        return math.log((hi ** (1 - g) - lo ** (1 - g)) / (1 - g))

    def score(g, h=1e-6):
        return -np.sum(np.log(e)) - e.size * (log_z(g + h) - log_z(g - h)) / (2 * h)

    return scipy.optimize.brentq(score, 1.01, 6.0, xtol=1e-13)


def test_power_law_mle_vs_brentq_and_fisher():
    rng = np.random.default_rng(7)
    lo, hi, gamma, n = 0.25, 4.0, 2.6, 800
    u01 = rng.uniform(size=n)
    e = (lo ** (1 - gamma) + u01 * (hi ** (1 - gamma) - lo ** (1 - gamma))) ** (1 / (1 - gamma))
    fit = fit_spectrum(e, lo, hi)
    ref = _pl_score_mle(e, lo, hi)
    assert fit.converged and fit.index == pytest.approx(ref, abs=1e-6)
    # Fisher information of the index: N Var_γ[ln E] (exact for the exponential family)
    g = fit.index
    z = scipy.integrate.quad(lambda x: x ** -g, lo, hi)[0]
    m1 = scipy.integrate.quad(lambda x: math.log(x) * x ** -g, lo, hi)[0] / z
    m2 = scipy.integrate.quad(lambda x: math.log(x) ** 2 * x ** -g, lo, hi)[0] / z
    assert fit.index_err == pytest.approx(1 / math.sqrt(n * (m2 - m1 ** 2)), rel=1e-5)


def test_power_law_coverage():
    """68 % intervals cover the true index: seed 11, 120 sets of 150 events.

    The count is Binomial(120, 0.683) (sd 5.1); the band [63, 101] is ±3.7 sd: a false
    failure once in ~5000 runs.
    """
    rng = np.random.default_rng(11)
    lo, hi, gamma = 1e-4, 3e-2, 2.0
    covered = 0
    for _ in range(120):
        u01 = rng.uniform(size=150)
        e = (lo ** (1 - gamma) + u01 * (hi ** (1 - gamma) - lo ** (1 - gamma))) ** (
            1 / (1 - gamma))
        fit = fit_spectrum(e, lo, hi)
        covered += abs(fit.index - gamma) <= fit.index_err
    assert 63 <= covered <= 101


@pytest.mark.slow  # ~5 s: two maximum-likelihood fits of simulated spectra
def test_cutoff_and_mixture_recovery():
    import jax

    from bayeslag.sources.spectra import PowerLaw, PowerLawCutoff

    e = np.asarray(PowerLawCutoff(1.5, 1.0, 0.1, 10.0).sample(jax.random.PRNGKey(3), (4000,)))
    fit = fit_spectrum(e, 0.1, 10.0, "power_law_cutoff")
    # seed fixed; 4 sigma bands (a false failure ~1e-4 per parameter)
    assert abs(fit.index - 1.5) < 4 * fit.index_err
    assert abs(fit.e_cut - 1.0) < 4 * fit.e_cut_err
    sig = np.asarray(PowerLaw(3.0, 0.3, 10.0).sample(jax.random.PRNGKey(4), (3000,)))
    bkg = np.asarray(PowerLaw(1.5, 0.3, 10.0).sample(jax.random.PRNGKey(5), (1000,)))
    mix = fit_spectrum(np.concatenate([sig, bkg]), 0.3, 10.0,
                       background=PowerLaw(1.5, 0.3, 10.0), background_fraction=0.25)
    assert abs(mix.index - 3.0) < 4 * mix.index_err
    naive = fit_spectrum(np.concatenate([sig, bkg]), 0.3, 10.0)
    assert naive.index < mix.index - 5 * mix.index_err  # the hard background biases it
    with pytest.raises(BuildError, match="outside the band"):
        fit_spectrum([0.1, 0.5], 0.2, 1.0)


# ----------------------------------------------------------------------------------------------
# background


def test_reflected_region_geometry():
    ra_p, dec_p = PKS_RA, -29.725555555556  # the runs' pointing: 0.5° north of the source
    regions = reflected_regions(ra_p, dec_p, PKS_RA, PKS_DEC, 0.11)
    assert len(regions) == 13  # floor(360° / 25.4°) − 1 at offset 0.5°, sep ≥ 0.22°
    pnt = SkyCoord(ra_p * u.deg, dec_p * u.deg)
    src = SkyCoord(PKS_RA * u.deg, PKS_DEC * u.deg)
    cs = SkyCoord([r[0] for r in regions] * u.deg, [r[1] for r in regions] * u.deg)
    np.testing.assert_allclose(cs.separation(pnt).deg, 0.5, atol=1e-9)
    assert np.all(cs.separation(src).deg >= 0.22 - 1e-9)
    pair = cs[:, None].separation(cs[None, :]).deg
    assert np.all(pair[~np.eye(len(regions), dtype=bool)] >= 0.22 - 1e-9)
    with pytest.raises(BuildError, match="too close"):
        reflected_regions(ra_p, dec_p, ra_p, dec_p - 0.05, 0.11)


def test_annulus_and_off_pulse_on_uniform_sky():
    """Isotropic, steady events: the estimates predict the ON counts (seed 2, 4σ bands)."""
    ev = _simulated(seed=2, n=60000, t_span=(0.0, 100.0), radius=12.0)
    sel = Selection(ra_deg=GRB_RA, dec_deg=GRB_DEC, on_radius_deg=2.0, reference_s=50.0,
                    t_window=(-10.0, 10.0))
    band = (1e-4, 1.0)
    on, _ = apply_selection(ev, sel)
    est = annulus_background(ev, sel, band, on.num_events, inner_deg=5.0, outer_deg=10.0)
    sigma = math.sqrt(on.num_events + est.expected_err ** 2)
    assert abs(est.expected - on.num_events) < 4 * sigma
    omega = (1 - math.cos(math.radians(2))) / (math.cos(math.radians(5))
                                                  - math.cos(math.radians(10)))
    assert est.alpha == pytest.approx(omega, rel=1e-12)
    assert est.fraction == pytest.approx(est.expected / on.num_events)
    off = off_pulse_background(ev, sel, band, on.num_events, (-45.0, -15.0))
    assert off.alpha == pytest.approx(20.0 / 30.0)
    assert abs(off.expected - on.num_events) < 4 * math.sqrt(on.num_events + off.expected_err ** 2)
    with pytest.raises(BuildError, match="overlaps the time window"):
        off_pulse_background(ev, sel, band, on.num_events, (-20.0, 0.0))


def test_reflected_background_real_runs(hess_dir):
    paths = sorted(hess_dir.glob("hess_dl3_dr1_obs_id_*.fits.gz"))
    sel = Selection(ra_deg=PKS_RA, dec_deg=PKS_DEC, on_radius_deg=0.11)
    est = reflected_background(paths, sel, (0.5, 10.0))
    assert len(est.per_run) == len(paths)
    assert est.num_on == sum(r["num_on"] for r in est.per_run)
    assert est.expected == pytest.approx(sum(r["expected"] for r in est.per_run))
    assert all(r["num_regions"] == 13 for r in est.per_run)
    ev = read_source_events(paths).events
    on, _ = apply_selection(ev, Selection(ra_deg=PKS_RA, dec_deg=PKS_DEC, on_radius_deg=0.11,
                                          e_range_tev=(0.5, 10.0)))
    assert on.num_events == est.num_on
    assert 0.0 < est.fraction < 0.2 and est.spectrum is not None


# ----------------------------------------------------------------------------------------------
# card writer and pipeline


@pytest.mark.parametrize("text", ['a "quoted" \\ back\\slash', "new\nline\ttab\r", "\x00\x1f\x7f",
                                  "é ü 😀 θ68", "'''\"\"\"", "[x] = {y}"])
def test_toml_string_round_trip(text):
    assert tomllib.loads(f"k = {toml_string(text)}")["k"] == text


def _card(**kw):
    base = {"name": "sim_card", "redshift": 0.5, "num_events": 10,
            "window": {"t_min": -1.0, "t_max": 5.0, "e_min": 1e-3, "e_max": 0.05},
            "template": {"kind": "tabulated", "edges": [-1.0, 2.0, 5.0], "heights": [1.0, 2.0]},
            "spectrum": {"kind": "power_law", "index": 2.0}, "note": 'say "hi"\nthere'}
    base.update(kw)
    return card_dict(**base)


def test_card_round_trip(tmp_path):
    bgs = [{"name": "off_source_annulus", "fraction": 0.1,
            "spectrum": {"kind": "power_law", "index": 2.5}}]
    path = write_card(_card(backgrounds=bgs, e_ref=3e-4), tmp_path / "c.toml")
    card = load_file(path)
    assert card.num_events == 10 and card.e_ref == 3e-4 and card.note == 'say "hi"\nthere'
    assert card.backgrounds[0][0] == "off_source_annulus" and card.backgrounds[0][1] == 0.1
    with pytest.raises(FileExistsError):
        write_card(_card(), path)
    with pytest.raises(ValueError, match="finite"):
        card_toml(_card(redshift=float("nan")))
    prov = {"command": "bayeslag source build --name \"x\"", "fit": {"index": 2.0, "err": 0.1},
            "steps": [{"a": 1}, {"a": 2}]}
    text = card_toml(_card(provenance=prov))
    assert tomllib.loads(text)["provenance"] == prov


def _stand_in_template(times, kind, t_min, t_max, **options):
    """A stand-in for build_template: a 6-bin histogram (+0.5) on the window."""
    edges = np.linspace(t_min, t_max, 7)
    counts, _ = np.histogram(times, edges)
    return (Tabulated(edges=tuple(edges.tolist()), heights=tuple((counts + 0.5).tolist())),
            {"rule": "stand-in histogram", "kind_asked": kind, "num_times": len(times)})


def test_pipeline_with_stand_in_template(tmp_path):
    ev = _simulated(seed=5, n=6000, t_span=(0.0, 100.0), radius=8.0)
    sel = Selection(ra_deg=GRB_RA, dec_deg=GRB_DEC, on_psf_k=1.6, reference_s=40.0,
                    t_window=(-5.0, 25.0))
    cfg = BuildConfig(name="sim_built", redshift=0.9, selection=sel, template_band=(1e-4, 3e-4),
                      fit_band=(3e-4, 0.1), template_kind="blocks", background="annulus")
    result = build_source(ev, cfg, template_builder=_stand_in_template, command=["test"])
    s = result.summary()
    on, _ = apply_selection(ev, sel)
    tmpl_n = int(np.count_nonzero((on.energy >= 1e-4) & (on.energy < 3e-4)))
    fit_mask = (on.energy >= 3e-4) & (on.energy <= 0.1)
    assert s["num_template_events"] == tmpl_n and s["num_fit_events"] == int(fit_mask.sum())
    assert s["e_ref_tev"] == pytest.approx(np.mean(on.energy[(on.energy >= 1e-4)
                                                             & (on.energy < 3e-4)]))
    assert 0 < s["background_fraction"] < 1  # the whole sky is background here
    card_path, ev_path = tmp_path / "card.toml", tmp_path / "events.csv"
    write_build(result, card_path, ev_path)
    card = load_file(card_path)
    assert card.num_events == s["num_fit_events"] and (card.t_min, card.t_max) == (-5.0, 25.0)
    assert (card.e_min, card.e_max) == (3e-4, 0.1) and not card.approximate
    assert card.backgrounds and card.backgrounds[0][1] == pytest.approx(s["background_fraction"])
    back = read_events(ev_path)
    assert back.meta.source == "sim_built" and back.num_events == card.num_events
    assert back.meta.timeref_s == 40.0
    with pytest.raises(FileExistsError):
        write_build(result, card_path, ev_path)
    prov = tomllib.loads(card_path.read_text())["provenance"]
    assert prov["template"]["info"]["rule"] == "stand-in histogram"
    assert prov["spectrum"]["index"] == pytest.approx(result.spectrum.index)


def test_pipeline_errors():
    ev = _simulated()
    sel = Selection(reference_s=1050.0, t_window=(-5.0, 5.0))
    with pytest.raises(BuildError, match="overlaps"):
        BuildConfig(name="x", redshift=0.1, selection=sel, template_band=(1e-4, 1e-3),
                    fit_band=(5e-4, 1e-2))
    with pytest.raises(BuildError, match="time window is needed"):
        BuildConfig(name="x", redshift=0.1, selection=Selection(), template_band=(1e-4, 1e-3),
                    fit_band=(1e-3, 1e-2))
    cfg = BuildConfig(name="x", redshift=0.1, selection=sel, template_band=(1e-4, 1e-3),
                      fit_band=(1e-3, 1e-2), background="reflected")
    with pytest.raises(BuildError, match="reflected' needs DL3"):
        build_source(ev, cfg, template_builder=_stand_in_template)
