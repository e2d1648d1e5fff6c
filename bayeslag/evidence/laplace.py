"""The Laplace approximation of ln Z (``method="laplace"``; see :mod:`bayeslag.evidence`).

The posterior mode is found in numpyro's unconstrained space, on the potential U(z) the bridge
sampler uses (numpyro's ``potential_energy``: every prior ``log_prob``, the likelihood factor
and the log-Jacobian of the transforms), by a damped Newton iteration with exact derivatives
(``jax.grad``, ``jax.hessian``); then

    ln Z ≈ −U(ẑ) + (d/2) ln 2π − ½ ln det H,   H = ∇²U(ẑ),

exact when the posterior is Gaussian in the unconstrained coordinates. Beside it, the leading
neglected term of the Laplace series (third and fourth derivatives at the mode) measures how far
the posterior is from that Gaussian.
"""

from __future__ import annotations

import math
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayeslag.evidence.densities import Densities, model_densities
from bayeslag.evidence.results import EvidenceResult
from bayeslag.numpyro_models import LagModel, ModelData

__all__ = ["LaplaceError", "laplace_evidence"]

#: what the Laplace estimate's (absent) error means, recorded in every result
LAPLACE_NOTE = ("Laplace approximation: exact for a Gaussian posterior in numpyro's "
                "unconstrained space; no Monte Carlo error (log_evidence_error is None). Its "
                "deterministic bias is of the order of details['second_order_term'], the "
                "leading neglected term of the Laplace series.")


class LaplaceError(ValueError):
    """No Laplace approximation: Newton did not converge, or H is not positive definite."""


class _LaplaceFunctions:
    """Jitted U, (U, ∇U, ∇²U) and the Laplace-series contractions of one model."""

    def __init__(self, dens: Densities) -> None:
        def u(z, data):
            return dens.potential(z, data)

        def fgh(z, data):
            f = lambda y: u(y, data)  # noqa: E731
            return f(z), jax.grad(f)(z), jax.hessian(f)(z)

        def series(z, chol, data):
            # whitened coordinates w: z = ẑ + L w with L Lᵀ = H⁻¹, so ∇²V(0) = I
            v = lambda w: u(z + chol @ w, data)  # noqa: E731
            w0 = jnp.zeros_like(z)
            t3 = jax.jacfwd(jax.hessian(v))(w0)  # V_ijk
            lap = lambda w: jnp.trace(jax.hessian(v)(w))  # noqa: E731
            a4 = jnp.trace(jax.hessian(lap)(w0))  # Σ_ij V_iijj
            a = jnp.einsum("iik->k", t3)
            return a4, jnp.sum(a * a), jnp.sum(t3 * t3)

        self.u = jax.jit(u)
        self.fgh = jax.jit(fgh)
        self.series = jax.jit(series)


_FUNCTIONS: dict[int, tuple[LagModel, _LaplaceFunctions]] = {}


def _functions(model: LagModel, dens: Densities) -> _LaplaceFunctions:
    entry = _FUNCTIONS.get(id(model))
    if entry is None or entry[0] is not model:
        entry = (model, _LaplaceFunctions(dens))
        _FUNCTIONS[id(model)] = entry
    return entry[1]


def _starting_points(model: LagModel, dens: Densities, posterior: Any) -> list[np.ndarray]:
    """Unconstrained starting points: from NUTS draws (median, best lp) or the prior median."""
    if posterior is not None:
        post = posterior["posterior"]
        missing = [s.name for s in model.sites if s.name not in post.data_vars]
        if missing:
            raise ValueError(f"posterior lacks the model's sites {', '.join(missing)}: "
                             "pass NUTS draws of this model")
        draws = {s.name: np.asarray(post[s.name].values) for s in model.sites}
        x = dens.flatten_draws(draws, lead=2)
        z = dens.unconstrain(x.reshape(-1, dens.dim))
        z = z[np.all(np.isfinite(z), axis=1)]
        if len(z) == 0:
            raise ValueError("posterior has no finite draw in the unconstrained space")
        starts = [np.median(z, axis=0)]
        if "sample_stats" in posterior.children and "lp" in posterior["sample_stats"].data_vars:
            lp = np.asarray(posterior["sample_stats"]["lp"].values).reshape(-1)
            if lp.shape[0] == x.reshape(-1, dens.dim).shape[0] and len(z) == lp.shape[0]:
                starts.append(z[int(np.nanargmax(lp))])
        return starts
    # the prior median of every site (median of 2001 prior draws, fixed seed), unconstrained
    keys = jax.random.split(jax.random.key(0), len(dens.sites))
    cols = []
    for k, s in zip(keys, dens.sites, strict=True):
        xs = np.median(np.asarray(dens.dists[s.name].sample(k, (2001,))), axis=0)
        zs = np.asarray(dens.transforms[s.name].inv(jnp.asarray(xs)))
        cols.append(np.reshape(zs, (-1,)))
    return [np.concatenate(cols)]


def _newton(fns: _LaplaceFunctions, data: ModelData, z0: np.ndarray, max_iter: int,
            tol: float) -> dict[str, Any]:
    """Damped (Levenberg–Marquardt) Newton minimisation of U from z0.

    A step solves (H + μ D) p = −∇U with D = diag(|H|) (μ = 0 whenever H is positive
    definite and the full step decreases U); μ grows tenfold on a rejected step. Converged when
    H is positive definite and the Newton decrement ∇Uᵀ H⁻¹ ∇U ≤ ``tol`` (twice the predicted
    decrease of U, in nats).
    """
    z = np.asarray(z0, dtype=np.float64)
    f, g, h = (np.asarray(v) for v in fns.fgh(jnp.asarray(z), data))
    if not np.isfinite(f):
        return {"z": z, "f": float(f), "converged": False, "iterations": 0, "decrement": np.inf,
                "n_evaluations": 1}
    mu = 0.0
    n_eval = 1
    decrement = np.inf
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        if not (np.all(np.isfinite(g)) and np.all(np.isfinite(h))):
            break
        try:
            c = np.linalg.cholesky(h)
            sol = np.linalg.solve(c.T, np.linalg.solve(c, g))
            decrement = float(g @ sol)
            if decrement <= tol:
                converged = True
                break
        except np.linalg.LinAlgError:
            decrement = np.inf
        scale = np.maximum(np.abs(np.diag(h)), 1e-12 * max(1.0, float(np.max(np.abs(h)))))
        accepted = False
        while mu < 1e16:
            try:
                c = np.linalg.cholesky(h + mu * np.diag(scale))
            except np.linalg.LinAlgError:
                mu = max(10.0 * mu, 1e-6)
                continue
            step = -np.linalg.solve(c.T, np.linalg.solve(c, g))
            z_new = z + step
            f_new, g_new, h_new = (np.asarray(v) for v in fns.fgh(jnp.asarray(z_new), data))
            n_eval += 1
            if np.isfinite(f_new) and f_new <= f + 1e-12 * max(1.0, abs(float(f))):
                z, f, g, h = z_new, f_new, g_new, h_new
                mu = 0.0 if mu < 1e-6 else mu / 10.0
                accepted = True
                break
            mu = max(10.0 * mu, 1e-6)
        if not accepted:
            break
    return {"z": z, "f": float(f), "g": g, "h": h, "converged": converged, "iterations": it,
            "decrement": decrement, "n_evaluations": n_eval}


def laplace_evidence(model: LagModel, data: ModelData, *, posterior: Any = None,
                     max_iter: int = 200, tol: float = 1e-10,
                     series: bool = True) -> EvidenceResult:
    """Log evidence by the Laplace approximation (``log_evidence(..., method="laplace")``).

    Parameters
    ----------
    model : LagModel
        The model (or a duck-typed model with ``sites`` and a NumPyro body).
    data : ModelData
        The model's data.
    posterior : xarray.DataTree, optional
        NUTS draws of this model and data: Newton starts from the draws' median and from the
        draw of highest ``lp`` (the lower U of the two converged points is kept). Without
        draws it starts from the prior median of every site.
    max_iter : int
        Newton iterations at most, per starting point.
    tol : float
        Convergence: Newton decrement ∇Uᵀ H⁻¹ ∇U ≤ ``tol`` (nats) with H positive definite.
    series : bool
        Also compute the leading neglected term of the Laplace series
        (``details["second_order_term"]``; third and fourth derivatives of U at the mode, a
        few compilations more).

    Returns
    -------
    EvidenceResult
        ``log_evidence_error`` is None (the approximation has no Monte Carlo error; see
        ``details["error_note"]``).

    Raises
    ------
    LaplaceError
        When Newton does not converge from any starting point, or the Hessian at the mode is
        not positive definite (the approximation does not exist there).
    """
    if int(max_iter) < 1:
        raise ValueError(f"laplace max_iter must be ≥ 1, got {max_iter!r}")
    if not (float(tol) > 0):
        raise ValueError(f"laplace tol must be > 0, got {tol!r}")
    t0 = time.perf_counter()
    dens = model_densities(model)
    fns = _functions(model, dens)
    d = dens.dim
    runs = [_newton(fns, data, z0, int(max_iter), float(tol))
            for z0 in _starting_points(model, dens, posterior)]
    good = [r for r in runs if r["converged"]]
    if not good:
        best = min(runs, key=lambda r: r["f"] if np.isfinite(r["f"]) else np.inf)
        raise LaplaceError(
            f"laplace: Newton did not converge to a mode with a positive definite Hessian "
            f"within max_iter = {max_iter} (Newton decrement {best['decrement']:.3g} > tol = "
            f"{tol:.3g} after {best['iterations']} iterations, U = {best['f']:.6g}); the "
            "posterior may have no interior mode (mass piled against a prior edge) or be "
            "multimodal")
    run = min(good, key=lambda r: r["f"])
    z_hat, h = run["z"], 0.5 * (run["h"] + run["h"].T)
    eig = np.linalg.eigvalsh(h)
    if not (eig[0] > 0 and np.all(np.isfinite(eig))):
        raise LaplaceError(f"laplace: the Hessian of the potential at the mode is not positive "
                           f"definite (smallest eigenvalue {eig[0]:.3g}); the Laplace "
                           "approximation does not exist here")
    log_det = float(np.sum(np.log(eig)))
    log_z = -run["f"] + 0.5 * d * math.log(2.0 * math.pi) - 0.5 * log_det
    x_hat, _ = dens.constrain(jnp.asarray(z_hat))
    mode = {k: np.asarray(v).tolist() for k, v in dens.unflatten(x_hat).items()}
    details: dict[str, Any] = {
        "dim": d, "mode": mode, "mode_unconstrained": z_hat.tolist(),
        "potential_at_mode": run["f"], "log_det_hessian": log_det,
        "hessian_eigenvalues_min_max": [float(eig[0]), float(eig[-1])],
        "newton_decrement": run["decrement"], "gradient_norm": float(np.linalg.norm(run["g"])),
        "iterations": run["iterations"], "n_starts": len(runs),
        "n_converged_starts": len(good), "n_fgh_evaluations": sum(r["n_evaluations"]
                                                                   for r in runs),
        "converged": True, "tol": float(tol), "error_note": LAPLACE_NOTE,
        "time_mode_s": time.perf_counter() - t0,
    }
    if series:
        t1 = time.perf_counter()
        chol = np.linalg.cholesky(np.linalg.inv(h))
        a4, b1, b2 = (float(v) for v in fns.series(jnp.asarray(z_hat), jnp.asarray(chol), data))
        # ln Z − ln Z_Laplace = −(1/8) Σ V_iijj + (1/8) Σ_k (Σ_i V_iik)² + (1/12) Σ V_ijk² + …
        # in coordinates where ∇²V = I (the O(1/N) term of the Laplace series; 1-D: f4/8 +
        # 5 f3²/24 of ∫ e^f, f = −V)
        c2 = -a4 / 8.0 + b1 / 8.0 + b2 / 12.0
        details.update({"second_order_term": c2, "log_evidence_second_order": log_z + c2,
                        "series_fourth_contraction": a4, "series_third_contractions": [b1, b2],
                        "time_series_s": time.perf_counter() - t1})
    details["time_s"] = time.perf_counter() - t0
    return EvidenceResult("laplace", float(log_z), None, details)
