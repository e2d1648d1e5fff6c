"""(e) The H.E.S.S. DL3 DR1 runs (skipped when absent): IRFs read, segments cover the GTIs."""

from __future__ import annotations

import numpy as np
import pytest

from bayeslag.irf import log_gauss_legendre, read_run_irfs
from bayeslag.irf.exposure import exposure_from_runs


@pytest.mark.slow
def test_runs_read_and_segments_cover_gtis(hess_dir):
    paths = sorted(hess_dir.glob("*.fits.gz"))
    assert len(paths) == 15
    runs = read_run_irfs(paths)
    nodes, w = log_gauss_legendre(0.25, 20.0, 96, 8)
    for r in runs:
        a = r.effective_area(nodes)
        assert np.all(a >= 0) and a.max() > 1e4  # m²: H.E.S.S. ~1e5 m² at TeV energies
        resp = r.response(0.5, 10.0, np.array([2.0]))
        assert 0.5 < resp[0] <= 1.0 + 1e-3
        assert 0.4 < r.offset_deg < 0.6  # DR1 wobble offset 0.5°
    ex = exposure_from_runs(runs, nodes, w, reference=runs[0].tstart)
    gti_total = sum(float(np.sum(r.gti[:, 1] - r.gti[:, 0])) for r in runs)
    assert np.isclose(np.sum(ex.seg_hi - ex.seg_lo), gti_total, rtol=1e-12)
    assert np.all(ex.seg_hi - ex.seg_lo <= 60.0 + 1e-9)
    # the source zenith (astropy) at each run's middle is within 1° of the AEFF header's
    # pointing zenith (the source is 0.5° from the pointing)
    for i, r in enumerate(runs):
        z = ex.zenith_deg[ex.run == i]
        assert abs(np.mean(z) - r.zenith_header_deg) < 1.0
