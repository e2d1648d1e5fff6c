"""The measured accuracy of ``source build-pulsar``'s time handling (README *Pulsars*).

Reuses the synthetic data of ``tests/building/test_pulsar_build.py`` (its seeds) and prints
the values its tests only bound: the fold-back error of barycentric times, the yearly Roemer
amplitude against AU/c · cos β, the interpolated light travel time against astropy's, the
topocentric round trip (and the float64 ulp of TIME there), and the fraction of pulse photons
near the pulse without and with barycentring.

Usage::

    .venv/bin/python benchmarks/pulsar_build_accuracy.py
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from astropy import units as u
from astropy.coordinates import EarthLocation, GeocentricTrueEcliptic, SkyCoord
from astropy.time import Time, TimeDelta

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "building"))
import test_pulsar_build as T

from bayeslag.building.pulsar import light_travel_time_s, seconds_since_epoch
from bayeslag.sources.pulsar import SECONDS_PER_DAY, Ephemeris, fold


def _turns(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs((a - b + 0.5) % 1.0 - 0.5)


def main() -> int:
    eph = T.EPH
    eph0 = Ephemeris(eph.frequency, eph.frequency_derivative, eph.frequency_second_derivative)

    rng = np.random.default_rng(2026)
    phi = rng.uniform(size=500)
    t = T._times_for_phases(phi, rng)
    dt, _ = seconds_since_epoch(T._barycentric_list(t, np.ones_like(t)), T.EPOCH_MJD,
                                barycentre=False)
    print("barycentric times, fold-back max error [turns]:", np.max(_turns(fold(dt, eph0), phi)))

    days = np.linspace(0.0, 365.25, 400)
    ev = T.EventList(time=days * SECONDS_PER_DAY, energy=np.ones_like(days),
                     meta=T.EventMeta(mjdref=T.EPOCH_MJD, timesys="TDB", ra_obj=T.CRAB_RA,
                                      dec_obj=T.CRAB_DEC))
    dt, _ = seconds_since_epoch(ev, T.EPOCH_MJD, barycentre=True, site=T.HESS_SITE)
    ltt = dt - days * SECONDS_PER_DAY
    beta = SkyCoord(T.CRAB_RA * u.deg, T.CRAB_DEC * u.deg).transform_to(
        GeocentricTrueEcliptic()).lat.rad
    amplitude, expect = 0.5 * (ltt.max() - ltt.min()), 499.00478 * math.cos(beta)
    print(f"Roemer amplitude [s]: {amplitude:.2f} against AU/c cos(beta) {expect:.2f} "
          f"(relative {amplitude / expect - 1:+.1e})")

    rng = np.random.default_rng(2026)
    loc = EarthLocation.from_geodetic(T.HESS_SITE[0] * u.deg, T.HESS_SITE[1] * u.deg,
                                      T.HESS_SITE[2] * u.m)
    secs = np.concatenate([n * 2 * SECONDS_PER_DAY + rng.uniform(0, 6 * 3600, 400)
                           for n in range(3)])
    tt = Time(56010, 0.8, format="mjd", scale="tt", location=loc) + TimeDelta(secs, format="sec")
    coord = SkyCoord(T.CRAB_RA * u.deg, T.CRAB_DEC * u.deg)
    direct = tt.light_travel_time(coord, kind="barycentric").to_value(u.s)
    print("interpolated light travel time, max error [s]:",
          np.max(np.abs(light_travel_time_s(tt, coord) - direct)))

    rng = np.random.default_rng(2026)
    phi = rng.uniform(size=300)
    t = T._times_for_phases(phi, rng)
    ev = T._topocentric_list(t, np.ones_like(t), direct=True)
    dt, _ = seconds_since_epoch(ev, T.EPOCH_MJD, barycentre=True, site=T.HESS_SITE)
    top = float(np.max(np.abs(ev.time)))
    print("topocentric round trip, max error [turns]:", np.max(_turns(fold(dt, eph0), phi)),
          "; float64 ulp of TIME there [turns]:", np.spacing(top) * eph.frequency)

    rng = np.random.default_rng(2026)
    phi, energy, is_signal = T._sample(rng, n_sig=2000, n_bg=2000)
    ev = T._topocentric_list(T._times_for_phases(phi, rng, days=3.0), energy)
    for barycentre in (False, True):
        kw = {"site": T.HESS_SITE} if barycentre else {}
        dt, _ = seconds_since_epoch(ev, T.EPOCH_MJD, barycentre=barycentre, **kw)
        near = _turns(fold(dt, eph0)[is_signal], T.PULSE_PHASE) < 3 * T.PULSE_SIGMA
        print(f"pulse photons within 3 sigma of the pulse, barycentre={barycentre}: "
              f"{near.mean():.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
