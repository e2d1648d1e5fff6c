"""The preconditioned NUTS of multi-dimensional fits (bayeslag.inference.nuts, issue 14).

``sample(..., precondition=True)`` (the default with more than one sampled dimension) runs NUTS
on whitened coordinates u, z = z₀ + L u, with L Lᵀ the inverse Hessian of the potential at the
initial point. The map is linear, so the target must not change. Checks:

* :func:`whitening_factor` against numpy's inverse (an independent route) on a random SPD
  matrix, on an indefinite one (|eigenvalues| kept) and on a non-finite one (identity);
* the posterior of λ and GRB 090510's spectral index (60 events; two dimensions, so an exact
  reference exists): means and standard deviations of the preconditioned NUTS draws against a
  dense 2-D grid of the same likelihood × prior, within ``NSIG`` = 4 Monte Carlo standard
  errors (``arviz_stats.mcse``, from the ESS). For a correct sampler each comparison fails with
  probability ≈ 6e-5, ≈ 2.5e-4 for the four; the seed (11) is fixed, so the test is
  deterministic. The run is 12 chains × (150 warm-up + 100 draws), the warm-up and draws of
  ``FAST_NUTS``, so it reuses the chain function that test_sbc.py and test_inference.py compile
  for the same model (the number of chains is not part of the compiled function). The grid:
  101 × 101 nodes over ±4 prior σ of λ and ±6 prior σ of the index (spacings 1.2 s/TeV and
  0.018, against posterior σ ≈ 5 s/TeV and ≈ 0.1: the trapezoid moments of these smooth
  densities are exact far below the Monte Carlo error). The grid posterior is also the
  posterior of the unpreconditioned sampler, which test_inference.py / test_sbc.py check.
* the ``lp`` of the draws equals the model's log density at the drawn values (the potential
  is evaluated at z = z₀ + L u, the draws are that same z).
"""

from __future__ import annotations

import arviz_stats as azs
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro.infer.util import log_density

import bayeslag  # noqa: F401  (float64)
from bayeslag.inference import sample
from bayeslag.inference.nuts import default_precondition, whitening_factor
from bayeslag.numpyro_models import build_model
from bayeslag.priors import parse_priors

from conftest import FAST_NUTS, GRB, NSIG

INDEX = f"{GRB}.spectrum.index"
# the priors of test_sbc.py's nuisance model and of test_inference.py's prior-file fit
PRIORS = {"lambda": {"dist": "normal", "loc": 0.0, "scale": 15.0},
          "nuisance": {GRB: {"spectrum.index": {"dist": "normal", "loc": 1.6, "scale": 0.15}}}}


def test_whitening_factor_inverts_the_hessian():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 4))
    h = a @ a.T + np.diag([1e-4, 1.0, 1e2, 1e4])  # scales over four decades
    factor = np.asarray(whitening_factor(h))
    np.testing.assert_allclose(factor @ factor.T, np.linalg.inv(h), rtol=1e-9,
                               atol=1e-12 * np.abs(np.linalg.inv(h)).max())
    np.testing.assert_allclose(factor.T @ h @ factor, np.eye(4), atol=1e-9)
    # negative curvature keeps its scale: L Lᵀ = diag(1/4, 1) for diag(4, −1)
    indefinite = np.asarray(whitening_factor(np.diag([4.0, -1.0])))
    np.testing.assert_allclose(indefinite @ indefinite.T, np.diag([0.25, 1.0]), atol=1e-14)
    np.testing.assert_array_equal(np.asarray(whitening_factor(np.full((2, 2), np.nan))),
                                  np.eye(2))


# ~45 s (12 chains of a 2-D model and a 101 × 101 grid); the default run keeps the whitening
# unit tests above, and every multi-dimensional NUTS test of the default run samples whitened
@pytest.mark.slow
def test_preconditioned_nuts_matches_2d_grid(grb_lag6):
    model = build_model("JP", [GRB], parse_priors(PRIORS, "test"))
    assert default_precondition(model)
    data = model.data([grb_lag6])
    run = {**FAST_NUTS, "num_chains": 12}
    dt = sample(model, data, rng_key=11, **run)
    assert dt.attrs["sampler"].count('"precondition": true') == 1
    post = dt["posterior"]
    assert int(dt["sample_stats"]["diverging"].values.sum()) == 0

    lam = np.linspace(-60.0, 60.0, 101)
    idx = np.linspace(1.6 - 0.9, 1.6 + 0.9, 101)
    grid_l, grid_i = (g.reshape(-1) for g in np.meshgrid(lam, idx, indexing="ij"))
    # three draws go through the same compiled log density as the grid (lp check below)
    picks = ((0, 0), (5, 50), (11, 99))
    draw_l = np.array([post["lam"].values[c, d] for c, d in picks])
    draw_i = np.array([post[INDEX].values[c, d] for c, d in picks])

    @jax.jit
    def logp(ls, xs):
        return jax.lax.map(lambda p: log_density(model, (data,), {},
                                                 {"lam": p[0], INDEX: p[1]})[0],
                           jnp.stack([ls, xs], axis=-1), batch_size=1024)

    out = np.asarray(logp(jnp.asarray(np.concatenate([grid_l, draw_l])),
                          jnp.asarray(np.concatenate([grid_i, draw_i]))))
    lp, lp_draws = out[:-3].reshape(101, 101), out[-3:]
    w = np.exp(lp - lp.max())
    marg_l = np.trapezoid(w, idx, axis=1)  # ∫ d index
    marg_l = marg_l / np.trapezoid(marg_l, lam)
    marg_i = np.trapezoid(w, lam, axis=0)  # ∫ dλ
    marg_i = marg_i / np.trapezoid(marg_i, idx)
    for name, x, m in (("lam", lam, marg_l), (INDEX, idx, marg_i)):
        mean = np.trapezoid(x * m, x)
        sd = np.sqrt(np.trapezoid((x - mean) ** 2 * m, x))
        da = post[name]
        mcse_mean = float(azs.mcse(da, method="mean").values)
        mcse_sd = float(azs.mcse(da, method="sd").values)
        assert abs(float(da.mean()) - mean) <= NSIG * mcse_mean, (name, float(da.mean()), mean)
        assert abs(float(da.std()) - sd) <= NSIG * mcse_sd, (name, float(da.std()), sd)

    # lp of the draws = log density at the drawn values (normal priors: the unconstrained
    # space is the constrained one, no Jacobian)
    lp_stats = np.array([dt["sample_stats"]["lp"].values[c, d] for c, d in picks])
    np.testing.assert_allclose(lp_stats, lp_draws, rtol=1e-10)
