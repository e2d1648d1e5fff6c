"""Diagnostics (arviz-stats) and summaries of a NUTS DataTree: λ intervals, limits on Λ.

See :mod:`bayeslag.inference` for the definition of the one-sided limits.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from bayeslag.physics import PLANCK_ENERGY_GEV, scale_from_lambda

__all__ = ["diagnose", "fit_summary", "lambda_summary", "sampled_variables", "summarize"]


def sampled_variables(tree: Any) -> list[str]:
    """Posterior variables that diagnostics are computed for: the sampled sites and λ."""
    model = json.loads(tree.attrs["model"])
    names = list(model["sites"])
    if "lam" in tree["posterior"].data_vars and "lam" not in names:
        names.append("lam")
    return names


def _per_var(ds: Any, reduce: str) -> dict[str, float]:
    out = {}
    for name, da in ds.data_vars.items():
        vals = np.asarray(da.values, dtype=np.float64)
        v = float(np.nanmax(vals) if reduce == "max" else np.nanmin(vals))
        out[str(name)] = v
    return out


def diagnose(tree: Any, var_names: Sequence[str] | None = None) -> dict[str, Any]:
    """Convergence diagnostics through arviz-stats.

    ``diagnostics_ok`` is the negation of ``arviz_stats.diagnose``'s ``has_errors``: no
    divergences, no transition at the maximum tree depth, E-BFMI ≥ 0.3 in every chain, bulk
    ESS ≥ 100 per chain and ESS/draws ≥ 0.001 for every variable, rank-normalised and folded
    R̂ ≤ 1.01. Values of R̂ (max over elements), bulk and tail ESS (min) per variable and
    E-BFMI per chain come from ``arviz_stats.rhat``, ``ess`` and ``bfmi``.
    """
    import arviz_stats as azs

    names = list(var_names) if var_names is not None else sampled_variables(tree)
    with warnings.catch_warnings():
        # arviz-stats 1.3.3 reads DataTree.ds inside diagnose, deprecated in xarray 2026.12
        # (FutureWarning, no effect on the result)
        warnings.filterwarnings("ignore", message="DataTree.ds is deprecated",
                                category=FutureWarning)
        has_errors, detail = azs.diagnose(tree, var_names=names, show_diagnostics=False,
                                          return_diagnostics=True)
    rhat = _per_var(azs.rhat(tree, var_names=names).dataset, "max")
    ess_bulk = _per_var(azs.ess(tree, var_names=names, method="bulk").dataset, "min")
    ess_tail = _per_var(azs.ess(tree, var_names=names, method="tail").dataset, "min")
    bfmi = np.asarray(azs.bfmi(tree)["energy"].values, dtype=np.float64).reshape(-1)
    problems = []
    div = detail.get("divergent", {}).get("n_divergent", 0)
    if div:
        problems.append(f"{div} divergent transitions")
    depth = detail.get("treedepth", {}).get("n_max", 0)
    if depth:
        problems.append(f"{depth} transitions at the maximum tree depth")
    failed = detail.get("bfmi", {}).get("failed_chains", [])
    if failed:
        problems.append(f"E-BFMI < 0.3 in chains {failed}")
    num_chains = int(tree["posterior"].sizes["chain"])
    low = [n for n, v in ess_bulk.items() if v < 100 * num_chains]
    low += [n for n in detail.get("ess", {}).get("bad_params", []) if n not in low]
    if low:
        problems.append(f"ESS below {100 * num_chains} for {', '.join(low)}")
    bad = detail.get("rhat", {}).get("bad_params", [])
    if bad:
        problems.append(f"R-hat above 1.01 for {', '.join(bad)}")
    if has_errors and not problems:
        problems.append("arviz_stats.diagnose reported a problem")
    return {
        "diagnostics_ok": not has_errors,
        "r_hat": rhat, "ess_bulk": ess_bulk, "ess_tail": ess_tail,
        "divergences": int(div), "tree_depth_saturated": int(depth),
        "bfmi": [float(b) for b in bfmi],
        "problems": problems,
    }


def _opt(x: Any) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def lambda_summary(tree: Any, *, order: int | None = None, H0: float | None = None,
                   var_name: str = "lam") -> dict[str, Any]:
    """Posterior summary of λ: mean, 68/95 % intervals, one-sided 95 % limits and Λ limits.

    Definitions in the module docstring (limits from the 5 % and 95 % quantiles of the full
    posterior of λ). Intervals are equal-tailed (``arviz_stats.eti``); Monte Carlo standard
    errors of the two limit quantiles from ``arviz_stats.mcse(method="quantile")``.
    Λ [GeV] and in units of E_P = 1.22089e19 GeV.
    """
    import arviz_stats as azs

    model = json.loads(tree.attrs["model"])
    order = int(order if order is not None else model["order"])
    H0 = float(H0 if H0 is not None else model["H0"])
    da = tree["posterior"][var_name]
    lam = np.asarray(da.values, dtype=np.float64).reshape(-1)
    eti68 = np.asarray(azs.eti(da, prob=0.68).values, dtype=np.float64)
    eti95 = np.asarray(azs.eti(da, prob=0.95).values, dtype=np.float64)
    up = float(np.quantile(lam, 0.95))
    lo = float(np.quantile(lam, 0.05))
    mcse_up = float(azs.mcse(da, method="quantile", prob=0.95).values)
    mcse_lo = float(azs.mcse(da, method="quantile", prob=0.05).values)
    notes = []
    sub = sup = None
    if up > 0:
        sub = float(scale_from_lambda(up, order, H0))
    else:
        notes.append("the 95 % quantile of λ is ≤ 0: no subluminal limit on Λ")
    if lo < 0:
        sup = float(scale_from_lambda(lo, order, H0))
    else:
        notes.append("the 5 % quantile of λ is ≥ 0: no superluminal limit on Λ")
    pos, neg = lam[lam > 0], lam[lam < 0]
    up_pos = float(np.quantile(pos, 0.95)) if pos.size >= 20 else None
    lo_neg = float(np.quantile(neg, 0.05)) if neg.size >= 20 else None
    out = {
        "lambda_mean": float(np.mean(lam)),
        "lambda_sd": float(np.std(lam, ddof=1)) if lam.size > 1 else None,
        "lambda_median": float(np.median(lam)),
        "lambda_ci68": [float(eti68[0]), float(eti68[1])],
        "lambda_ci95": [float(eti95[0]), float(eti95[1])],
        "lambda_upper95_subluminal": up,
        "lambda_lower95_superluminal": lo,
        "lambda_upper95_mcse": _opt(mcse_up),
        "lambda_lower95_mcse": _opt(mcse_lo),
        "Lambda_limit_subluminal_GeV": sub,
        "Lambda_limit_superluminal_GeV": sup,
        "Lambda_limit_subluminal_EP": None if sub is None else sub / PLANCK_ENERGY_GEV,
        "Lambda_limit_superluminal_EP": None if sup is None else sup / PLANCK_ENERGY_GEV,
        "lambda_fraction_positive": float(np.mean(lam > 0)),
        "lambda_upper95_given_positive": up_pos,
        "lambda_lower95_given_negative": lo_neg,
        "lambda_unit": f"s TeV^-{order}",
        "lambda_notes": notes,
    }
    return out


def fit_summary(tree: Any, *, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The fit summary (the ``summary.json`` of ``bayeslag fit``)."""
    import arviz_stats as azs

    model = json.loads(tree.attrs["model"])
    sampler = json.loads(tree.attrs["sampler"])
    const = tree["constant_data"]
    kappa = dict(zip(model["sources"], np.asarray(
        const["kappa_star_at_card_values"].values).tolist(), strict=True))
    out: dict[str, Any] = {
        "model": model["model"], "order": model["order"], "sources": model["sources"],
        "num_events": dict(zip(model["sources"], np.asarray(
            const["num_events"].values).astype(int).tolist(), strict=True)),
        "H0": model["H0"], "Om0": model["Om0"],
        "kappa_star": kappa,
        "lambda_prior": model["lambda_prior_text"],
        "sign_marginalised": model["sign_marginalised"],
        "priors": model["sites"],
    }
    lam_keys = ("lambda_mean", "lambda_ci68", "lambda_ci95", "lambda_upper95_subluminal",
                "lambda_lower95_superluminal", "Lambda_limit_subluminal_GeV",
                "Lambda_limit_superluminal_GeV")
    if "lam" in tree["posterior"].data_vars:
        out.update(lambda_summary(tree))
        card_params = set(json.loads(tree.attrs["dispersion_card"])["parameters"])
        if any(k < 0 for k in kappa.values()) and not card_params & set(model["sites"]):
            out["lambda_notes"].append(
                "κ_* < 0 for " + ", ".join(k for k, v in kappa.items() if v < 0)
                + ": λ > 0 advances high-energy photons there (the sign convention of λ is "
                "kept, as in bayeslag.frequentist)")
    else:
        out.update({k: None for k in lam_keys})
        out["lambda_notes"] = ["λ is fixed in this fit"]
    params = {}
    for name in sampled_variables(tree):
        da = tree["posterior"][name]
        e68 = np.asarray(azs.eti(da, prob=0.68).values, dtype=np.float64)
        e95 = np.asarray(azs.eti(da, prob=0.95).values, dtype=np.float64)
        params[name] = {"mean": np.asarray(da.mean(("chain", "draw")).values).tolist(),
                        "sd": np.asarray(da.std(("chain", "draw")).values).tolist(),
                        "ci68": e68.tolist(), "ci95": e95.tolist()}
    out["parameters"] = params
    out.update(diagnose(tree))
    out.update({"num_chains": sampler["num_chains"], "num_warmup": sampler["num_warmup"],
                "num_samples": sampler["num_samples"], "chain_method": sampler["chain_method"],
                "sampling_wall_time_s": float(tree.attrs["sampling_wall_time_s"]),
                "log_likelihood_per": tree.attrs["log_likelihood_per"]})
    if extra:
        out.update(extra)
    return out


#: The old name of :func:`fit_summary` (kept for existing code).
summarize = fit_summary
