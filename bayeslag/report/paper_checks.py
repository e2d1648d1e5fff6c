"""What the paper says next to its Figs. 2–4, checked against the study's tables.

:func:`paper_checks` evaluates each statement of arXiv:2412.16048 on the aggregated tables of
:mod:`bayeslag.study` and says whether this run agrees, with the criterion it used; the paper
report (:mod:`bayeslag.report.paper`) prints them next to each figure.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bayeslag.report.markdown import sig as fmt

__all__ = ["Check", "first_row", "paper_checks"]


def first_row(tables: Any, **where: Any) -> dict[str, Any] | None:
    """The first row of the study tables matching ``where`` (column=value), or None."""
    rows = tables.select(**where)
    return rows[0] if rows else None


class Check(dict):
    """One statement of the paper, checked against this run's tables.

    Keys ``figure``, ``statement`` (the paper's words), ``paper`` (its number, if any), ``ours``
    (from the tables), ``criterion``, ``agrees`` (bool, or None when the run lacks the data)
    and ``paper_counterpart`` (False for a check this run adds that the paper does not make,
    such as the Bayes factors or the statements about a reference card other than JP: the
    report counts those apart from the paper's statements).
    """


def _check(figure: str, statement: str, paper: Any, ours: Any, criterion: str,
           agrees: bool | None, *, counterpart: bool = True) -> Check:
    return Check(figure=figure, statement=statement, paper=paper, ours=ours,
                 criterion=criterion, agrees=None if agrees is None else bool(agrees),
                 paper_counterpart=bool(counterpart))


def _med(tables: Any, key: str, **where: Any) -> float:
    row = first_row(tables, **where)
    return math.nan if row is None else float(row.get(f"{key}_median", math.nan))


def paper_checks(tables: Any) -> list[Check]:
    """The paper's statements next to Figs. 2–4, each evaluated on the tables.

    Criteria (stated in each check): orderings compare medians over realisations; "near" a
    number means within a factor of 2 (our source cards are approximations of the paper's,
    flagged ``approximate`` in the cards); the discrimination strength compares the median
    significance with the paper's 4.3 σ within ± 1 σ.
    """
    from bayeslag.sources import load_source

    cfg = tables.config
    models = list(cfg["models"])
    ref = cfg["reference_model"]
    checks: list[Check] = []
    stats = list(cfg["statistics"])
    srcs = list(cfg["sources"])
    has_all = any(r["data"] == "all" for r in tables.rows)

    # Fig. 2 -- JP systematically highest
    for stat in stats:
        datas = [*srcs, "all"] if has_all else srcs
        wins, total, losers = 0, 0, []
        for d in datas:
            vals = {m: _med(tables, "Lambda_subluminal_EP", injection="none", statistics=stat,
                            data=d, model=m) for m in models}
            finite = {m: v for m, v in vals.items() if math.isfinite(v)}
            if "JP" not in finite or len(finite) < 2:
                continue
            total += 1
            best = max(finite, key=finite.get)
            if best == "JP":
                wins += 1
            else:
                losers.append(f"{d}: {best} {fmt(finite[best])} > JP {fmt(finite['JP'])} E_P")
        if total:
            checks.append(_check(
                "Fig. 2", f"JP gives systematically higher Λ limits than the other models "
                f"({stat})", "JP highest", f"JP highest in {wins} of {total} data sets"
                + (f" ({'; '.join(losers)})" if losers else ""),
                "JP's median frequentist subluminal Λ limit is the largest of the cards in "
                "every source and the combination", wins == total))
    # Fig. 2 -- DSR1, DSR2, CInd weaker at low z
    low = min(srcs, key=lambda s: load_source(s).redshift)
    for stat in stats:
        jp = _med(tables, "Lambda_subluminal_EP", injection="none", statistics=stat, data=low,
                  model="JP")
        weaker = {}
        for m in ("DSR1", "DSR2", "CInd"):
            if m in models:
                v = _med(tables, "Lambda_subluminal_EP", injection="none", statistics=stat,
                         data=low, model=m)
                weaker[m] = v
        if weaker and math.isfinite(jp):
            ratios = {m: v / jp for m, v in weaker.items()}
            checks.append(_check(
                "Fig. 2", f"at low redshift DSR1, DSR2 and CInd give significantly lower limits "
                f"than JP ({stat}, {low})", "lower",
                ", ".join(f"{m}/JP = {fmt(r)}" for m, r in ratios.items()),
                "each ratio of median limits < 0.8", all(r < 0.8 for r in ratios.values())))
    # Fig. 2 -- combined boosted DSR2 near 0.16 E_P, JP about E_P
    if has_all and "boosted" in stats:
        dsr2 = _med(tables, "Lambda_subluminal_EP", injection="none", statistics="boosted",
                    data="all", model="DSR2")
        jp = _med(tables, "Lambda_subluminal_EP", injection="none", statistics="boosted",
                  data="all", model="JP")
        if math.isfinite(dsr2) and math.isfinite(jp):
            checks.append(_check(
                "Fig. 2", "combined boosted: DSR2 compatible with Λ > 0.16 E_P", 0.16,
                round(dsr2, 4), "within a factor 2 of 0.16 E_P", 0.08 <= dsr2 <= 0.32))
            checks.append(_check(
                "Fig. 2", "combined boosted: JP leads to a bound of the order of E_P", 1.0,
                round(jp, 4), "within a factor 2 of 1 E_P (the paper: 'of the order of')",
                0.5 <= jp <= 2.0))
            checks.append(_check(
                "Fig. 2", "combined boosted: ratio DSR2 / JP of the limits", 0.16,
                round(dsr2 / jp, 4), "within a factor 2 of 0.16", 0.08 <= dsr2 / jp <= 0.32))
    # Figs. 3, 4 -- the paper's statements are about JP-injected sets compared with JP
    inj = cfg.get("injected_statistics") or []
    if inj and (cfg["injected_model"] != "JP" or ref != "JP"):
        stat = "boosted" if "boosted" in inj else inj[0]
        lam0 = float(cfg["lambda_injected"])
        rec = _med(tables, "lambda_min", injection="injected", statistics=stat, data="all",
                   model=cfg["injected_model"])
        checks.append(_check(
            "Fig. 3", f"the injected card ({cfg['injected_model']}) reconstructs the injected "
            "lag (no paper counterpart)", lam0, round(rec, 4),
            "|median λ_min − λ_inj| < 5 % of λ_inj", abs(rec - lam0) < 0.05 * abs(lam0),
            counterpart=False))
        others = [m for m in models if m != ref]
        lnb = {m: _med(tables, "ln_B", injection="injected", statistics=stat, data="all",
                       model=m) for m in others}
        sig = {m: _med(tables, "lr_significance", injection="injected", statistics=stat,
                       data="all", model=m) for m in others}
        checks.append(_check(
            "Fig. 4 (Bayesian)", f"ln B({ref} vs X) > 0 for every other card on "
            f"{cfg['injected_model']}-injected sets (no paper counterpart)", "—",
            ", ".join(f"{m} {fmt(v)}" for m, v in lnb.items()), "median ln B > 0",
            all(v > 0 for v in lnb.values()), counterpart=False))
        checks.append(_check(
            "Fig. 4", f"the likelihood ratio prefers {ref} to every other card (no paper "
            "counterpart)", "—", ", ".join(f"{m} {fmt(v)}σ" for m, v in sig.items()),
            "median significance > 0", all(v > 0 for v in sig.values()), counterpart=False))
        return checks
    if inj and has_all:
        stat = "boosted" if "boosted" in inj else inj[0]
        lam0 = float(cfg["lambda_injected"])
        rec = {m: _med(tables, "lambda_min", injection="injected", statistics=stat, data="all",
                       model=m) for m in models}
        if math.isfinite(rec.get("JP", math.nan)):
            checks.append(_check(
                "Fig. 3", "the lag reconstructed with JP corresponds to the injected lag",
                lam0, round(rec["JP"], 4), "|median λ_min − λ_inj| < 5 % of λ_inj",
                abs(rec["JP"] - lam0) < 0.05 * abs(lam0)))
        over = [m for m in models if m not in ("JP", "DSR2")]
        if over:
            checks.append(_check(
                "Fig. 3", "a wrong model overestimates λ (all but DSR2)", f"> {fmt(lam0)}",
                ", ".join(f"{m} {fmt(rec[m])}" for m in over), "median λ_min > λ_inj for each",
                all(rec[m] > lam0 for m in over)))
        if "DSR2" in models:
            checks.append(_check(
                "Fig. 3", "DSR2 underestimates λ, with the sign inverted", "< 0",
                round(rec["DSR2"], 4), "median λ_min < 0", rec["DSR2"] < 0))
        zero_ok = []
        for m in models:
            row = first_row(tables, injection="injected", statistics=stat, data="all", model=m)
            if row is None:
                continue
            lo, hi = row["lambda_lim_low_median"], row["lambda_lim_high_median"]
            zero_ok.append((m, not (lo <= 0.0 <= hi)))
        if zero_ok:
            checks.append(_check(
                "Fig. 3", "no model obtains a lag compatible with zero", "none",
                ", ".join(m for m, ok in zero_ok if not ok) or "none",
                "0 outside the median [λ_lim,low, λ_lim,high] for every card",
                all(ok for _, ok in zero_ok)))
    # Fig. 4 -- discrimination
    if inj:
        stat = "boosted" if "boosted" in inj else inj[0]
        others = [m for m in models if m != ref]
        sig = {(g, m): _med(tables, "lr_significance", injection="injected", statistics=stat,
                            data=g, model=m) for g in ("AGN", "GRB", "all") for m in others}
        if has_all and others:
            top = max(others, key=lambda m: sig[("all", m)])
            checks.append(_check(
                "Fig. 4", "no model is excluded at 5σ with this sample", "< 5σ",
                f"largest median: {top} {fmt(sig[('all', top)])}σ",
                "median significance (all sources) < 5 for every card",
                all(sig[("all", m)] < 5 for m in others)))
        if "DSR2" in others and has_all:
            checks.append(_check(
                "Fig. 4", "DSR2 reaches 4.3σ (strong hint of exclusion)", 4.3,
                round(sig[("all", "DSR2")], 3), "median within ± 1σ of 4.3",
                abs(sig[("all", "DSR2")] - 4.3) <= 1.0))
        if {"RekaP", "SpaM"} <= set(others) and len(others) > 2 and has_all:
            order = sorted(others, key=lambda m: sig[("all", m)])
            checks.append(_check(
                "Fig. 4", "RekaP and SpaM are the most poorly excluded", "RekaP, SpaM lowest",
                ", ".join(f"{m} {fmt(sig[('all', m)])}" for m in order),
                "the two smallest median significances (all sources)",
                set(order[:2]) == {"RekaP", "SpaM"}))
        grb_driven = [m for m in ("DSR2", "RekaP", "SpaM") if m in others]
        if grb_driven and all(np.isfinite(sig.get((g, m), np.nan)) for g in ("AGN", "GRB")
                              for m in grb_driven):
            checks.append(_check(
                "Fig. 4", "for DSR2, RekaP and SpaM the combination is driven by the GRBs",
                "GRB > AGN", ", ".join(f"{m}: GRB {fmt(sig[('GRB', m)])} vs AGN "
                                        f"{fmt(sig[('AGN', m)])}" for m in grb_driven),
                "median significance GRB-only > AGN-only",
                all(sig[("GRB", m)] > sig[("AGN", m)] for m in grb_driven)))
        agn_help = [m for m in ("DSR1", "CInd") if m in others]
        if agn_help and has_all and all(np.isfinite(sig.get(("GRB", m), np.nan))
                                        for m in agn_help):
            checks.append(_check(
                "Fig. 4", "the AGNs clearly help in discriminating DSR1 and CInd", "all > GRB",
                ", ".join(f"{m}: all {fmt(sig[('all', m)])} vs GRB {fmt(sig[('GRB', m)])}"
                          for m in agn_help),
                "median significance all sources > GRB-only",
                all(sig[("all", m)] > sig[("GRB", m)] for m in agn_help)))
        if has_all:
            lnb = {m: _med(tables, "ln_B", injection="injected", statistics=stat, data="all",
                           model=m) for m in others}
            checks.append(_check(
                "Fig. 4 (Bayesian)", f"ln B({ref} vs X) > 0 for every other card: the Bayes "
                "factor favours the injected model (no paper counterpart)", "—",
                ", ".join(f"{m} {fmt(v)}" for m, v in lnb.items()), "median ln B > 0",
                all(v > 0 for v in lnb.values()), counterpart=False))
    return checks


