"""Benchmark of bayeslag's likelihood and limits against a plain NumPy/SciPy implementation.

Both run in the same process on the same data (benchmarks/numpy_reference.py is the NumPy/SciPy
version: vectorised over events, adaptive ``scipy.integrate.quad`` for N_s(λ), bounded Brent for
λ_min and ``brentq`` for the crossings, Python loops over λ, realisations and cards).

(a) One Mkn 501 data set (``simulate(seed, "mkn501_magic2005", "JP", 0, boost=b)``, realisation
    0) at boost 1 and 10: the profile and the limits of the six paper cards (JP, SpaM, RekaP,
    CInd, DSR1, DSR2). bayeslag: ``frequentist.lag_limits`` once per card (its first call
    compiles; later calls reuse the compiled scan, so repeat timings contain no retracing), and
    the jitted inner piece ``frequentist.source_profile`` called once for the six cards (the
    likelihood of one source depends on λ only through μ = λ κ_*, so one μ profile serves every
    card; ``lag_limits`` redoes it per card). NumPy: one λ fit per card (what an analyst would
    naturally write), and the same μ trick for fairness. Target: ≥ 30× after compilation.
(b) 1000 boosted realisations (``boost=10``, JP, λ = 0; seed + 1) of all four sources, limits for
    the six cards per source and combined. bayeslag: ``frequentist.study_limits`` end to end
    (cold: it jits inside, so tracing and compilation are included), plus an instrumented
    replica of its two stages (per-source exact grids of L_S and dL_S/dμ; Hermite searches) that
    separates compilation from run time per source. NumPy: ``--numpy-realizations`` realisations
    (per card, and with the μ trick), extrapolated linearly × (realizations / n) — clearly an
    extrapolation. Targets: ≥ 100× and under 5 minutes on a 2-core machine. The simulation time
    is reported separately and is not part of (b).

Usage::

    .venv/bin/python benchmarks/bench_likelihood.py [--realizations 1000]
        [--numpy-realizations 3] [--chunk-size 100] [--seed 20260501]
        [--out benchmarks/results/likelihood.json] [--parts a,b]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import scipy

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy_reference as nr
from _machine import cpu_model, load_average

import bayeslag
from bayeslag import frequentist as fq
from bayeslag._internal.jaxtools import chunked
from bayeslag._internal.rootfind import hermite_interpolant, profile_search
from bayeslag.cards import load as load_card
from bayeslag.likelihood import (
    EventData,
    batch_event_data,
    profile_function,
    signal_normalisation,
)
from bayeslag.physics import kappa_star
from bayeslag.simulate import simulate
from bayeslag.sources import available_sources, load_source

MODELS = nr.MODELS
MKN = "mkn501_magic2005"
ORDER = 1


# ----------------------------------------------------------------------------------------------
# machine facts and timing


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


class Timer:
    """Wall and process CPU time of a block (CPU/wall > 1: several cores used; < 1: the process
    waited, e.g. for a CPU taken by another process)."""

    def __enter__(self):
        self.load = load_average()
        self._w, self._c = time.perf_counter(), _cpu()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self._w
        self.cpu = _cpu() - self._c

    def record(self) -> dict:
        return {"wall_s": round(self.wall, 4), "cpu_s": round(self.cpu, 4),
                "cpu_per_wall": round(self.cpu / self.wall, 2) if self.wall > 0 else None,
                "load_average_at_start": self.load}


def _best(times: list[float]) -> dict:
    return {"best_s": round(min(times), 4), "median_s": round(statistics.median(times), 4),
            "all_s": [round(t, 4) for t in times]}


def _limits_dict(x) -> dict:
    """A LagLimits, a numpy_reference.Limits or a row of study arrays as plain floats."""
    if isinstance(x, nr.Limits):
        return {"lambda_min": x.x_min, "lambda_lim_low": x.x_low, "lambda_lim_high": x.x_high,
                "neg2logL_min": x.f_min}
    d = x.to_dict() if hasattr(x, "to_dict") else x
    return {k: (math.nan if d[k] is None else float(d[k]))
            for k in ("lambda_min", "lambda_lim_low", "lambda_lim_high", "neg2logL_min")}


def _worst(diffs: list[dict]) -> dict:
    keys = ("lambda_min_over_width", "lambda_lim_low", "lambda_lim_high", "neg2logL_min_abs")
    return {k: float(max(d[k] for d in diffs)) for k in keys}


# ----------------------------------------------------------------------------------------------
# (a) one Mkn 501 data set


def _mu_profile(data, model, grid):
    # own function object: its jit cache is separate from lag_limits', so its first call
    # shows its own compilation
    return fq.source_profile(data, model, ORDER, grid)


def _pieces(data, model, grid, repeats: int) -> dict:
    """Warm timings of the parts of one μ profile (public functions, own jits)."""
    f_scan = jax.jit(lambda d, m, g: jax.lax.map(profile_function(d, m, ORDER), g))
    f_vmap = jax.jit(lambda d, m, g: jax.vmap(profile_function(d, m, ORDER))(g))
    f_one = jax.jit(lambda d, m, mu: profile_function(d, m, ORDER)(mu))
    f_norm = jax.jit(lambda mu, m: signal_normalisation(mu, m, ORDER))
    mu = grid[grid.shape[0] // 2 + 3]
    calls = {
        "grid_scan_lax_map_65_points_s": lambda: f_scan(data, model, grid),
        "grid_scan_vmap_65_points_s": lambda: f_vmap(data, model, grid),
        "one_L_S_evaluation_s": lambda: f_one(data, model, mu),
        "one_N_s_evaluation_s": lambda: f_norm(mu, model),
    }
    out = {}
    for name, call in calls.items():
        jax.block_until_ready(call())
        times = []
        for _ in range(max(repeats, 3)):
            t0 = time.perf_counter()
            jax.block_until_ready(call())
            times.append(time.perf_counter() - t0)
        out[name] = round(min(times), 6)
    return out


def _mu_to_lambda(res_mu, kappa: float) -> dict:
    """frequentist.lambda_result on host floats: λ = μ/κ, the limits swap where κ < 0."""
    low, high = float(res_mu.x_low) / kappa, float(res_mu.x_high) / kappa
    if kappa < 0:
        low, high = high, low
    return {"x_min": float(res_mu.x_min) / kappa, "f_min": float(res_mu.f_min),
            "x_low": low, "x_high": high}


def part_a(seed: int, repeats: int, numpy_repeats: int) -> dict:
    card = load_source(MKN)
    kap_bl = {m: float(kappa_star(card.redshift, load_card(m))) for m in MODELS}
    kap_np = {m: {MKN: nr.kappa_star(card.redshift, m)} for m in MODELS}
    out = {"source": MKN, "seed": seed, "realisation": 0,
           "kappa_star": kap_bl, "runs": []}
    for boost in (1, 10):
        batch = simulate(seed, MKN, "JP", 0.0, boost=boost)
        keep = batch.mask[0]
        t, e = np.asarray(batch.time[0][keep]), np.asarray(batch.energy[0][keep])
        data = EventData(jnp.asarray(t), jnp.asarray(e), jnp.ones(t.size, bool))
        row: dict = {"boost": boost, "num_events": int(t.size)}
        print(f"(a) {MKN}, boost {boost}: {t.size} events")

        # bayeslag lag_limits: first call (compiles), then the six cards, best of `repeats`
        with Timer() as tm:
            fq.lag_limits([(data, MKN)], "JP")
        row["bayeslag_lag_limits_first_call"] = tm.record()
        six = []
        for _ in range(repeats):
            with Timer() as tm:
                res_bl = {m: fq.lag_limits([(data, MKN)], m) for m in MODELS}
            six.append(tm.wall)
        row["bayeslag_lag_limits_six_cards"] = _best(six)
        # the six cards in one call (issue 15): lag_limits_many, one μ profile for all
        fq.lag_limits_many([(data, MKN)], MODELS)
        many = []
        for _ in range(repeats):
            with Timer() as tm:
                res_many = fq.lag_limits_many([(data, MKN)], MODELS)
            many.append(tm.wall)
        row["bayeslag_lag_limits_many_six_cards"] = _best(many)
        row["agreement_lag_limits_many_vs_lag_limits"] = max(
            abs(getattr(r, k) - getattr(res_bl[r.model], k)) / abs(getattr(res_bl[r.model], k))
            for r in res_many for k in ("lambda_min", "lambda_lim_low", "lambda_lim_high"))

        # bayeslag inner piece: one jitted μ profile for the six cards
        model = card.model()
        grid = fq.mu_grid(card, ORDER)
        prof = jax.jit(_mu_profile)
        with Timer() as tm:
            jax.block_until_ready(prof(data, model, grid))
        row["bayeslag_source_profile_first_call"] = tm.record()
        once, only = [], []
        for _ in range(repeats):
            with Timer() as tm:
                jax.block_until_ready(prof(data, model, grid))
            only.append(tm.wall)
            with Timer() as tm:
                # one compiled μ profile, fetched once; λ = μ/κ per card on the host
                res_mu = jax.device_get(prof(data, model, grid))
                lam = {m: _mu_to_lambda(res_mu, kap_bl[m]) for m in MODELS}
            once.append(tm.wall)
        row["bayeslag_source_profile_call"] = _best(only)
        row["bayeslag_mu_profile_six_cards"] = _best(once)

        # where bayeslag's time goes in (a): pieces of the μ profile (warm, best of repeats)
        row["bayeslag_pieces"] = _pieces(data, model, grid, repeats)
        b_call = min(six) / len(MODELS)
        row["bayeslag_pieces"]["lag_limits_per_call_s"] = round(b_call, 5)
        row["bayeslag_pieces"]["lag_limits_overhead_per_call_s"] = round(b_call - min(only), 5)

        # NumPy/SciPy: one λ fit per card, and the μ trick
        like = nr.SourceLikelihood(MKN, t, e, order=ORDER)
        naive, trick = [], []
        for _ in range(numpy_repeats):
            like.evaluations = 0
            with Timer() as tm:
                res_np = nr.card_limits([like], MODELS, kap_np, mu_trick=False)
            naive.append(tm.wall)
            evals_naive = like.evaluations
            like.evaluations = 0
            with Timer() as tm:
                res_np_mu = nr.card_limits([like], MODELS, kap_np, mu_trick=True)
            trick.append(tm.wall)
            evals_trick = like.evaluations
        row["numpy_per_card"] = {**_best(naive), "likelihood_evaluations": evals_naive}
        row["numpy_mu_trick"] = {**_best(trick), "likelihood_evaluations": evals_trick}

        # agreement (NumPy vs lag_limits; bayeslag μ-once vs lag_limits)
        diffs_naive = [nr.compare(res_np["per_source"][MKN][m], res_bl[m].to_dict())
                       for m in MODELS]
        diffs_trick = [nr.compare(res_np_mu["per_source"][MKN][m], res_bl[m].to_dict())
                       for m in MODELS]
        diffs_once = [nr.compare(nr.Limits(lam[m]["x_min"], lam[m]["f_min"], lam[m]["x_low"],
                                           lam[m]["x_high"], False), res_bl[m].to_dict())
                      for m in MODELS]
        row["agreement_numpy_per_card_vs_lag_limits"] = _worst(diffs_naive)
        row["agreement_numpy_mu_trick_vs_lag_limits"] = _worst(diffs_trick)
        row["agreement_bayeslag_mu_once_vs_lag_limits"] = _worst(diffs_once)
        row["limits"] = {m: {"bayeslag": _limits_dict(res_bl[m]),
                             "numpy": _limits_dict(res_np["per_source"][MKN][m])}
                         for m in MODELS}
        b_six = row["bayeslag_lag_limits_six_cards"]["best_s"]
        b_once = row["bayeslag_mu_profile_six_cards"]["best_s"]
        n_naive = row["numpy_per_card"]["best_s"]
        n_trick = row["numpy_mu_trick"]["best_s"]
        b_many = row["bayeslag_lag_limits_many_six_cards"]["best_s"]
        row["speedup"] = {
            "numpy_per_card_vs_bayeslag_lag_limits_many": round(n_naive / b_many, 1),
            "numpy_mu_trick_vs_bayeslag_lag_limits_many": round(n_trick / b_many, 1),
            "per_card_vs_per_card": round(n_naive / b_six, 1),
            "mu_once_vs_mu_once": round(n_trick / b_once, 1),
            "numpy_per_card_vs_bayeslag_mu_once": round(n_naive / b_once, 1),
            "numpy_mu_trick_vs_bayeslag_lag_limits": round(n_trick / b_six, 1),
        }
        row["compile_s"] = {
            "lag_limits": round(row["bayeslag_lag_limits_first_call"]["wall_s"]
                                - b_six / len(MODELS), 3),
            "source_profile": round(row["bayeslag_source_profile_first_call"]["wall_s"]
                                    - b_once, 3),
        }
        first = row["bayeslag_lag_limits_first_call"]["wall_s"]
        print(f"    bayeslag lag_limits first call {first:.2f} s (compile ≈ "
              f"{row['compile_s']['lag_limits']:.2f} s); six cards {b_six * 1e3:.1f} ms; "
              f"μ profile once + six cards {b_once * 1e3:.1f} ms")
        print(f"    pieces: {row['bayeslag_pieces']}")
        print(f"    NumPy per card {n_naive:.2f} s ({evals_naive} L_S evaluations), μ trick "
              f"{n_trick:.2f} s ({evals_trick})")
        print(f"    speed-up per card {row['speedup']['per_card_vs_per_card']}×, μ once "
              f"{row['speedup']['mu_once_vs_mu_once']}× (target ≥ 30×)")
        print(f"    agreement NumPy vs lag_limits: {row['agreement_numpy_per_card_vs_lag_limits']}")
        out["runs"].append(row)
    return out


# ----------------------------------------------------------------------------------------------
# (b) the study over realisations


def _study_breakdown(datas: dict, models: list[str], chunk_size: int, num: int) -> dict:
    """The two stages of frequentist.study_limits, instrumented (same code, AOT compiled)."""
    cards = [load_card(m) for m in models]
    src_cards = {s: load_source(s) for s in datas}
    kappa = {m: {s: float(kappa_star(sc.redshift, load_card(m))) for s, sc in
                 src_cards.items()} for m in models}
    grids, values, derivs, stages = {}, {}, {}, {}
    num_grid, conc = fq._STUDY_GRID_POINTS, fq._STUDY_CONCENTRATION
    for s, data in datas.items():
        grid = fq.mu_grid(src_cards[s], ORDER, num=num_grid, concentration=conc)
        model = src_cards[s].model()
        fn = jax.jit(jax.vmap(lambda d, m=model, g=grid: fq.source_grid_profile(d, m, ORDER, g)))
        chunk = jax.tree_util.tree_map(lambda x: x[:chunk_size], data)
        with Timer() as tc:
            compiled = fn.lower(chunk).compile()
        with Timer() as tr:
            v, d = chunked(compiled, (data,), num, chunk_size)
        grids[s], values[s], derivs[s] = grid, jnp.asarray(v), jnp.asarray(d)
        n_ev = int(np.shape(data.time)[1])
        stages[s] = {"events_per_realisation": n_ev, "grid_points": num_grid,
                     "compile": tc.record(), "run": tr.record(),
                     "run_per_realisation_ms": round(1e3 * tr.wall / num, 3),
                     "ns_per_event_and_grid_point": round(1e9 * tr.wall / (num * n_ev
                                                                            * num_grid), 2)}
        print(f"    stage 1 {s:18s} {n_ev:6d} events × {num_grid} μ points: compile "
              f"{tc.wall:5.2f} s, run {tr.wall:7.2f} s (cpu/wall {tr.cpu / tr.wall:.2f})")

    # one compiled single-source search serves every source (same shapes, grid an argument)
    single = jax.jit(jax.vmap(lambda v, d, g: profile_search(hermite_interpolant(g, v, d), g,
                                                             values=v), in_axes=(0, 0, None)))
    first = next(iter(datas))
    with Timer() as tc:
        c_single = single.lower(values[first], derivs[first], grids[first]).compile()
    comp_single, run_single = tc.wall, 0.0
    per_source = {}
    for s in datas:
        with Timer() as tr:
            res_mu = jax.block_until_ready(c_single(values[s], derivs[s], grids[s]))
            per_source[s] = {m: fq._as_numpy(fq.lambda_result(res_mu, kappa[m][s]))
                             for m in models}
        run_single += tr.wall
    names = list(datas)
    # as study_limits does it: κ_S and the λ grid are arguments, one compilation for all cards
    src_grids = [grids[n] for n in names]
    comb = jax.jit(jax.vmap(
        lambda vs, ds, k, g: fq._search_interpolated(src_grids, vs, ds,
                                                     [k[i] for i in range(len(names))], g),
        in_axes=(0, 0, None, None)))
    args = (tuple(values[n] for n in names), tuple(derivs[n] for n in names))
    ks_all = {c_.name: jnp.asarray([kappa[c_.name][s] for s in names]) for c_ in cards}
    lg_all = {c_.name: fq.lambda_grid([src_cards[s] for s in names],
                                      [kappa[c_.name][s] for s in names], ORDER, num=num_grid,
                                      concentration=conc) for c_ in cards}
    with Timer() as tc:
        c_comb = comb.lower(*args, ks_all[cards[0].name], lg_all[cards[0].name]).compile()
    comp_comb = tc.wall
    combined = {}
    with Timer() as tr:
        for c_ in cards:
            combined[c_.name] = fq._as_numpy(jax.block_until_ready(
                c_comb(*args, ks_all[c_.name], lg_all[c_.name])))
    run_comb = tr.wall
    stages["hermite_searches"] = {
        "single_source_compile_s": round(comp_single, 3),
        "single_source_run_s": round(run_single, 3),
        "combined_compile_s": round(comp_comb, 3), "combined_run_s": round(run_comb, 3)}
    print(f"    stage 2 Hermite searches: compile single {comp_single:.2f} s + combined "
          f"{comp_comb:.2f} s (one compilation for the six cards), run "
          f"{run_single + run_comb:.2f} s")
    return {"stages": stages, "per_source": per_source, "combined": combined}


def _study_row(study, source: str | None, model: str, r: int) -> dict:
    d = study.per_source[source][model] if source else study.combined[model]
    return {k: float(d[k][r]) for k in ("lambda_min", "lambda_lim_low", "lambda_lim_high",
                                         "neg2logL_min")}


def part_b(seed: int, num: int, num_numpy: int, chunk_size: int) -> dict:
    names = available_sources()
    out: dict = {"seed": seed, "realizations": num, "boost": 10, "injected": "JP, λ = 0",
                 "models": list(MODELS), "chunk_size": chunk_size, "simulation": {}}
    batches = {}
    print(f"(b) simulating {num} boosted realisations of {', '.join(names)}")
    for s in names:
        with Timer() as tm:
            batches[s] = simulate(seed, s, "JP", 0.0, boost=10, num_realizations=num)
        out["simulation"][s] = {**tm.record(), "events_per_realisation":
                                batches[s].num_slots}
        print(f"    {s:18s} {batches[s].num_slots:6d} events/realisation: {tm.wall:.1f} s "
              "(includes the simulator's compilation)")
    datas = {s: batch_event_data(b) for s, b in batches.items()}

    print(f"(b) bayeslag study_limits, {num} realisations × 4 sources × 6 cards, chunk "
          f"{chunk_size}")
    with Timer() as tm:
        study = fq.study_limits(datas, list(MODELS), chunk_size=chunk_size)
    out["bayeslag_study_limits"] = tm.record()
    print(f"    end to end (cold: tracing + compilation + run) {tm.wall:.1f} s "
          f"(cpu/wall {tm.cpu / tm.wall:.2f})")
    print("(b) the same stages instrumented (AOT compile, then run):")
    with Timer() as tm:
        bd = _study_breakdown(datas, list(MODELS), chunk_size, num)
    stages = bd["stages"]
    source_stages = [k for k in stages if k in names]
    compile_total = sum(stages[k]["compile"]["wall_s"] for k in source_stages)
    compile_total += (stages["hermite_searches"]["single_source_compile_s"]
                      + stages["hermite_searches"]["combined_compile_s"])
    run_total = sum(stages[k]["run"]["wall_s"] for k in source_stages)
    run_total += (stages["hermite_searches"]["single_source_run_s"]
                  + stages["hermite_searches"]["combined_run_s"])
    keys = ("lambda_min", "lambda_lim_low", "lambda_lim_high")
    same = max(max(float(np.nanmax(np.abs(bd["per_source"][s][m][k]
                                          - study.per_source[s][m][k])))
                   for s in names for m in MODELS for k in keys),
               max(float(np.nanmax(np.abs(bd["combined"][m][k] - study.combined[m][k])))
                   for m in MODELS for k in keys))
    out["bayeslag_breakdown"] = {"stages": stages, "compile_s": round(compile_total, 3),
                                 "run_s": round(run_total, 3), "wall_s": round(tm.wall, 3),
                                 "max_abs_difference_to_study_limits": same}
    print(f"    compile {compile_total:.1f} s, run {run_total:.1f} s")

    # NumPy on the first num_numpy realisations, per card and with the μ trick
    kap_np = {m: {s: nr.kappa_star(load_source(s).redshift, m) for s in names} for m in MODELS}
    per_real: dict = {"per_card": [], "mu_trick": []}
    evals: dict = {"per_card": [], "mu_trick": []}
    diffs: dict = {"per_card": [], "mu_trick": []}
    print(f"(b) NumPy/SciPy on {num_numpy} realisation(s):")
    for r in range(num_numpy):
        likes = []
        for s in names:
            b = batches[s]
            keep = b.mask[r]
            likes.append(nr.SourceLikelihood(s, b.time[r][keep], b.energy[r][keep], ORDER))
        for variant, trick in (("per_card", False), ("mu_trick", True)):
            for lk in likes:
                lk.evaluations = 0
            with Timer() as tm:
                res = nr.card_limits(likes, MODELS, kap_np, mu_trick=trick)
            per_real[variant].append(tm.wall)
            evals[variant].append({lk.name: lk.evaluations for lk in likes})
            for m in MODELS:
                for s in names:
                    diffs[variant].append(nr.compare(res["per_source"][s][m],
                                                     _study_row(study, s, m, r)))
                diffs[variant].append(nr.compare(res["combined"][m],
                                                 _study_row(study, None, m, r)))
            print(f"    realisation {r} {variant:8s}: {tm.wall:7.1f} s "
                  f"({sum(evals[variant][-1].values())} L_S evaluations)")
    numpy_rows = {}
    for variant in per_real:
        mean = statistics.fmean(per_real[variant])
        numpy_rows[variant] = {
            "realizations_timed": num_numpy,
            "per_realisation_s": [round(x, 3) for x in per_real[variant]],
            "mean_per_realisation_s": round(mean, 3),
            "extrapolated_total_s": round(mean * num, 1),
            "extrapolated": True,
            "likelihood_evaluations_per_realisation": evals[variant][0],
            "agreement_vs_study_limits": _worst(diffs[variant]),
        }
    out["numpy"] = numpy_rows

    # where the NumPy time goes: one N_s quadrature vs one vectorised event sum per source
    prof = {}
    for lk in likes:
        mus = nr.sinh_grid(nr.GRID_SPAN * lk.mu_range(), 21)
        with Timer() as tq:
            for mu in mus:
                lk.normalisation(mu)
        with Timer() as tf:
            for mu in mus:
                lk(mu)
        prof[lk.name] = {"events": lk.num_events,
                         "quad_N_s_ms": round(1e3 * tq.wall / mus.size, 3),
                         "full_L_S_ms": round(1e3 * tf.wall / mus.size, 3)}
    out["numpy"]["cost_per_evaluation"] = prof

    total = out["bayeslag_study_limits"]["wall_s"]
    out["speedup"] = {
        "numpy_per_card_vs_study_limits_end_to_end":
            round(numpy_rows["per_card"]["extrapolated_total_s"] / total, 1),
        "numpy_mu_trick_vs_study_limits_end_to_end":
            round(numpy_rows["mu_trick"]["extrapolated_total_s"] / total, 1),
        "numpy_per_card_vs_study_run_only":
            round(numpy_rows["per_card"]["extrapolated_total_s"] / run_total, 1),
        "numpy_mu_trick_vs_study_run_only":
            round(numpy_rows["mu_trick"]["extrapolated_total_s"] / run_total, 1),
    }
    print(f"    speed-up (extrapolated NumPy / study_limits end to end): per card "
          f"{out['speedup']['numpy_per_card_vs_study_limits_end_to_end']}×, μ trick "
          f"{out['speedup']['numpy_mu_trick_vs_study_limits_end_to_end']}× (target ≥ 100×); "
          f"study_limits {total:.0f} s (target < 300 s)")
    print(f"    agreement NumPy (exact) vs study_limits (Hermite): "
          f"{numpy_rows['per_card']['agreement_vs_study_limits']}")
    return out


# ----------------------------------------------------------------------------------------------


def _json_safe(x):
    """NaN (unbounded limits) → null, ±inf → "inf"/"-inf": strict JSON."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, float | np.floating):
        x = float(x)
        if math.isnan(x):
            return None
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return x
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realizations", type=int, default=1000)
    parser.add_argument("--numpy-realizations", type=int, default=3,
                        help="realisations timed with NumPy in (b), extrapolated linearly")
    parser.add_argument("--chunk-size", type=int, default=100)
    parser.add_argument("--seed", type=int, default=20260501,
                        help="(a) uses this seed, (b) seed + 1")
    parser.add_argument("--repeats", type=int, default=7, help="bayeslag repeats in (a)")
    parser.add_argument("--numpy-repeats", type=int, default=3, help="NumPy repeats in (a)")
    parser.add_argument("--parts", default="a,b")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results"
                        / "likelihood.json")
    args = parser.parse_args(argv)
    parts = set(args.parts.split(","))

    machine = {
        "nproc": os.cpu_count(), "cpu_model": cpu_model(), "platform": platform.platform(),
        "python": sys.version.split()[0], "jax": jax.__version__, "numpy": np.__version__,
        "scipy": scipy.__version__, "bayeslag": bayeslag.__version__,
        "jax_backend": jax.default_backend(), "jax_devices": [str(d) for d in jax.devices()],
        "load_average_at_start": load_average(),
    }
    print(f"machine: {machine['nproc']} CPUs ({machine['cpu_model']}), jax {machine['jax']} "
          f"({machine['jax_backend']}), numpy {machine['numpy']}, scipy {machine['scipy']}, "
          f"load average {machine['load_average_at_start']}")
    result: dict = {
        "command": "benchmarks/bench_likelihood.py " + " ".join(
            argv if argv is not None else sys.argv[1:]),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": machine,
        "settings": {"realizations": args.realizations,
                     "numpy_realizations": args.numpy_realizations,
                     "chunk_size": args.chunk_size, "seed": args.seed, "repeats": args.repeats,
                     "numpy_repeats": args.numpy_repeats, "models": list(MODELS),
                     "numpy_quad": f"scipy.integrate.quad in log E, epsrel {nr.QUAD_EPSREL}, "
                                   "points at template features crossing the window edges",
                     "numpy_search": "65-point sinh scan, minimize_scalar(bounded), brentq"},
    }
    start = time.perf_counter()
    if "a" in parts:
        result["a"] = part_a(args.seed, args.repeats, args.numpy_repeats)
    if "b" in parts:
        result["b"] = part_b(args.seed + 1, args.realizations, args.numpy_realizations,
                             args.chunk_size)
    machine["load_average_at_end"] = load_average()
    result["benchmark_wall_s"] = round(time.perf_counter() - start, 1)
    targets = {}
    if "a" in result:
        targets["a_30x_after_compilation"] = {
            f"boost_{r['boost']}": {"per_card": r["speedup"]["per_card_vs_per_card"] >= 30,
                                    "mu_once": r["speedup"]["mu_once_vs_mu_once"] >= 30}
            for r in result["a"]["runs"]}
    if "b" in result:
        b = result["b"]
        targets["b_100x"] = {
            "per_card": b["speedup"]["numpy_per_card_vs_study_limits_end_to_end"] >= 100,
            "mu_trick": b["speedup"]["numpy_mu_trick_vs_study_limits_end_to_end"] >= 100}
        targets["b_under_300_s_end_to_end"] = b["bayeslag_study_limits"]["wall_s"] < 300
        targets["b_under_300_s_run_only"] = b["bayeslag_breakdown"]["run_s"] < 300
    result["targets_met"] = targets
    print(f"targets: {json.dumps(targets)}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(_json_safe(result), indent=2, allow_nan=False) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
