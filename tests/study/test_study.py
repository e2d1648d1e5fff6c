"""Tests of the study runner (bayeslag.study): determinism, resume after a kill, the dask
executor, configuration mismatches and the accuracy of the quadrature posteriors.

The tiny study below (4 realisations in chunks of 2, Mkn 501 and GRB 090510 boosted ×10, JP and
DSR2, no lag and the JP Planck-scale lag) runs once per module; the other tests reuse it.
"""

from __future__ import annotations

import json
import math
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bayeslag  # noqa: F401  (float64)
from bayeslag.cards import load
from bayeslag.likelihood import EventData, profile_function
from bayeslag.sources import load_source
from bayeslag.study import (
    StudyConfig,
    StudyConfigMismatch,
    StudyIncomplete,
    aggregate,
    chunk_events,
    chunk_seed,
    chunk_specs,
    run_study,
    write_tables,
)

from conftest import GRB, MKN, REPO_ROOT

SOURCES = (MKN, GRB)
CONFIG = StudyConfig(realizations=4, chunk_size=2, statistics=("boosted",),
                     injected_statistics=("boosted",), sources=SOURCES, models=("JP", "DSR2"),
                     seed=11)
CONFIG_EXPR = ("StudyConfig(realizations=4, chunk_size=2, statistics=('boosted',), "
               "injected_statistics=('boosted',), sources=('mkn501_magic2005', "
               "'grb090510_lat'), models=('JP', 'DSR2'), seed=11)")


def _assert_tables_equal(a, b) -> None:
    """Bit-identical tables: the same rows (NaN = NaN) and the same per-realisation arrays."""
    assert a.config == b.config
    assert len(a.rows) == len(b.rows)
    for ra, rb in zip(a.rows, b.rows, strict=True):
        assert ra.keys() == rb.keys()
        for k in ra:
            va, vb = ra[k], rb[k]
            if isinstance(va, float) and math.isnan(va):
                assert isinstance(vb, float) and math.isnan(vb), k
            else:
                assert va == vb, (k, va, vb)
    assert a.per_realization.keys() == b.per_realization.keys()
    for k, v in a.per_realization.items():
        np.testing.assert_array_equal(v, b.per_realization[k], err_msg=k)


def _chunk_files(d: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(d)): (p.stat().st_ino, p.stat().st_mtime_ns)
            for p in sorted(d.glob("chunks/*/*.npz"))}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("study") / "a"
    run_study(CONFIG, d, progress=False)
    return d, aggregate(d)


# ----------------------------------------------------------------------------------------------
# configuration


def test_config_hash_round_trip_and_seeds():
    """The hash survives to_dict/from_dict, changes with the seed; chunk seeds depend on the
    chunk's identity only."""
    again = StudyConfig.from_dict(json.loads(json.dumps(CONFIG.to_dict())))
    assert again.hash == CONFIG.hash
    assert StudyConfig.from_dict({**CONFIG.to_dict(), "seed": 12}).hash != CONFIG.hash
    assert CONFIG.combinations == (("all", SOURCES),)
    full = StudyConfig()
    assert [n for n, _ in full.combinations] == ["AGN", "GRB", "all"]
    assert full.datasets == (("standard", "none"), ("boosted", "none"),
                             ("boosted", "injected"))
    assert abs(full.lambda_injected - 34.62192) < 1e-4  # Λ = E_P in JP at H0 = 73
    s = chunk_seed(1, "grb090510_lat", "boosted", "none", 3)
    assert s == chunk_seed(1, "grb090510_lat", "boosted", "none", 3)
    assert len({s, chunk_seed(2, "grb090510_lat", "boosted", "none", 3),
                chunk_seed(1, "grb090510_lat", "standard", "none", 3),
                chunk_seed(1, "grb090510_lat", "boosted", "injected", 3),
                chunk_seed(1, "grb090510_lat", "boosted", "none", 4)}) == 5
    grid_specs, analysis_specs = chunk_specs(CONFIG)
    assert len(grid_specs) == 2 * 2 * 2 and len(analysis_specs) == 2 * 2
    assert len({g["seed"] for g in grid_specs}) == len(grid_specs)


@pytest.mark.parametrize("kwargs, match", [
    ({"statistics": ("huge",)}, "unknown statistics"),
    ({"reference_model": "SpaM"}, "reference_model"),
    ({"realizations": 0}, "realizations"),
    ({"prior": -1.0}, "prior"),
    ({"combinations": (("x", ("grb090510_lat",)),)}, "combination"),
])
def test_config_rejects_bad_values(kwargs, match):
    base = {"realizations": 4, "chunk_size": 2, "sources": SOURCES, "models": ("JP", "DSR2")}
    with pytest.raises(ValueError, match=match):
        StudyConfig(**{**base, **kwargs})


def test_unknown_model_lists_available():
    with pytest.raises(KeyError, match="unknown model"):
        StudyConfig(models=("JP", "JP3"))


# ----------------------------------------------------------------------------------------------
# runner


def test_rerun_is_deterministic_and_finished_dirs_are_skipped(reference, tmp_path):
    """Same configuration → identical tables; a second run on a finished directory rewrites
    nothing."""
    d_a, tab_a = reference
    before = _chunk_files(d_a)
    assert len(before) == 8 + 4
    run_study(CONFIG, d_a, progress=True)  # nothing to do; the bars must still work
    assert _chunk_files(d_a) == before
    d_b = tmp_path / "b"
    run_study(CONFIG, d_b, progress=False)
    _assert_tables_equal(tab_a, aggregate(d_b))


def test_resume_after_kill(reference, tmp_path):
    """SIGKILL a run after its first chunk file appears; the restart keeps the finished chunks
    (same inode and mtime) and ends with the tables of an uninterrupted run."""
    d_ref, tab_ref = reference
    d = tmp_path / "killed"
    code = textwrap.dedent(f"""
        from bayeslag.study import StudyConfig, run_study
        run_study({CONFIG_EXPR}, {str(d)!r}, progress=False)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=REPO_ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 300
        while not list(d.glob("chunks/grid/*.npz")):
            if proc.poll() is not None:
                pytest.fail(f"the study subprocess ended early: "
                            f"{proc.stderr.read().decode()[-2000:]}")
            if time.monotonic() > deadline:
                pytest.fail("no chunk file after 300 s")
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    done = _chunk_files(d)
    assert 1 <= len(done) < 12, "the kill must leave the study unfinished"
    with pytest.raises(StudyIncomplete, match="missing"):
        aggregate(d)
    run_study(CONFIG, d, progress=False)
    after = _chunk_files(d)
    assert len(after) == 12
    for name, stat in done.items():
        assert after[name] == stat, f"{name} was recomputed"
    assert not list(d.glob("chunks/*/.*.tmp"))
    _assert_tables_equal(tab_ref, aggregate(d))
    # and the chunk files themselves are identical to the uninterrupted run's
    for name in after:
        a, b = np.load(d_ref / name), np.load(d / name)
        for k in a.files:
            if k != "seconds":
                np.testing.assert_array_equal(a[k], b[k], err_msg=f"{name}:{k}")


def _run_dask(tmp_path, processes: bool):
    # distributed may warn about its own environment (e.g. an unreachable dashboard port);
    # those are no concern of the results, which the test compares bit for bit
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = run_study(CONFIG, tmp_path / f"dask-{processes}", executor="dask", n_workers=2,
                      processes=processes, progress=False)
    return aggregate(d)


def test_dask_threads_match_local(reference, tmp_path):
    """A 2-worker LocalCluster (threads in this process) gives bit-identical tables."""
    _assert_tables_equal(reference[1], _run_dask(tmp_path, processes=False))


@pytest.mark.slow
def test_dask_processes_match_local(reference, tmp_path):
    """A 2-worker LocalCluster of processes (each compiles its own JAX code) gives
    bit-identical tables."""
    _assert_tables_equal(reference[1], _run_dask(tmp_path, processes=True))


def test_config_mismatch_is_an_error(reference, tmp_path):
    d_a, _ = reference
    other = StudyConfig.from_dict({**CONFIG.to_dict(), "seed": 12})
    with pytest.raises(StudyConfigMismatch, match=r"another configuration.*seed"):
        run_study(other, d_a, progress=False)
    # a chunk of another configuration inside a fresh directory is refused too
    d = tmp_path / "mixed"
    run_study_dir = d / "chunks" / "grid"
    run_study_dir.mkdir(parents=True)
    first = sorted((d_a / "chunks" / "grid").glob("*.npz"))[0]
    shutil.copy(first, run_study_dir / first.name)
    with pytest.raises(StudyConfigMismatch, match="made by configuration"):
        run_study(other, d, progress=False)


def test_aggregate_needs_every_chunk(reference, tmp_path):
    d = tmp_path / "partial"
    shutil.copytree(reference[0], d)
    sorted((d / "chunks" / "analysis").glob("*.npz"))[-1].unlink()
    with pytest.raises(StudyIncomplete, match="1 of 2 analysis chunks missing"):
        aggregate(d)
    with pytest.raises(FileNotFoundError, match="not a study directory"):
        aggregate(tmp_path / "nothing")


def test_write_tables(reference, tmp_path):
    _, tab = reference
    paths = write_tables(tab, tmp_path)
    assert [p.name for p in paths] == ["study_summary.csv", "study_summary.json",
                                       "study_per_realization.npz"]
    doc = json.loads(paths[1].read_text())  # strict JSON: NaN written as null
    assert doc["config"]["hash"] == CONFIG.hash
    assert len(doc["rows"]) == len(tab.rows) == 2 * 3 * 2  # datasets × groups × models
    lines = paths[0].read_text().splitlines()
    assert len(lines) == 1 + len(tab.rows)
    with np.load(paths[2]) as z:
        assert set(z.files) == set(tab.per_realization)


# ----------------------------------------------------------------------------------------------
# physics of the tables


def test_tables_make_sense(reference):
    """JP reconstructs the injected lag; single sources cannot discriminate (Δ = 0, and ln B
    is only the prior-rounding term); λ = 0 gives limits on both sides."""
    _, tab = reference
    lam = CONFIG.lambda_injected
    jp_all = tab.select(injection="injected", data="all", model="JP")[0]
    assert abs(jp_all["lambda_min_median"] - lam) < 10.0  # σ_λ ≈ 1.7 s/TeV per realisation
    assert abs(jp_all["post_median_median"] - lam) < 10.0
    for r in tab.select(kind="source"):
        assert r["lr_delta_median"] == 0.0
    for r in tab.select(injection="none", model="JP"):
        assert r["lambda_lim_low_median"] < 0 < r["lambda_lim_high_median"]
        assert r["post_lower95_median"] < 0 < r["post_upper95_median"]
        assert r["Lambda_subluminal_GeV_median"] > 0
    assert tab.select(injection="injected", data="all", model="JP")[0]["ln_B_median"] == 0.0


def test_single_source_bayes_factor_is_the_prior_rounding(reference):
    """For one source, Z_card = ∫ L(μ) dμ / (2 w_card |κ_card|) with the same ∫ for every
    card, so ln B(JP vs card) = ln(w_card |κ_card|) − ln(w_JP |κ_JP|) exactly (the default
    prior is uniform on ±4 μ-ranges / |κ| rounded to 3 significant figures). Tolerance 1e-6:
    the trapezoid rule on ~2000 nodes across the posterior is far more accurate than that, and
    the likelihood mass outside the prior is < e^-30."""
    from bayeslag.numpyro_models import default_lambda_prior

    _, tab = reference
    for s in SOURCES:
        card = load_source(s)
        w = {m: float(default_lambda_prior(load(m), [card]).params["high"])
             for m in CONFIG.models}
        for stat, inj in CONFIG.datasets:
            lnb = tab.per_realization[f"{inj}/{stat}/{s}/DSR2/ln_B"]
            expected = (math.log(w["DSR2"] * abs(tab.kappa["DSR2"][s]))
                        - math.log(w["JP"] * abs(tab.kappa["JP"][s])))
            np.testing.assert_allclose(lnb, expected, rtol=0, atol=1e-6)


def _exact_posterior(x: np.ndarray, f: np.ndarray, half_width: float) -> dict[str, float]:
    """Trapezoid posterior summaries of exp(−f/2) U(−w, w) on nodes x (NumPy, float64)."""
    f_ref = f.min()
    dens = np.exp(-0.5 * (f - f_ref))
    seg = 0.5 * np.diff(x) * (dens[1:] + dens[:-1])
    mass = seg.sum()
    cdf = np.concatenate([[0.0], np.cumsum(seg)]) / mass
    q = np.interp([0.05, 0.5, 0.95], cdf, x)
    return {"post_lower95": q[0], "post_median": q[1], "post_upper95": q[2],
            "log_evidence": -0.5 * f_ref + math.log(mass) - math.log(2 * half_width)}


def test_quadrature_matches_exact_likelihood(reference):
    """The study's posterior limits and ln Z (Hermite-interpolated grids) against the exact
    likelihood (:func:`bayeslag.likelihood.profile_function`, the function the frequentist
    scans use) evaluated on the same pass-2 nodes, and on 4× finer nodes.

    Case: the combination Mkn 501 + GRB 090510, boosted ×10, JP lag at Λ = E_P, analysed with
    JP (posterior σ ≈ 1.7 s/TeV, dominated by GRB 090510) and DSR2 (σ ≈ 60 s/TeV). Measured
    (seed 11): limits agree to < 1e-3 σ and ln Z to < 1e-3. Tolerances: 0.01 σ on the
    quantiles and 0.01 on ln Z — far below the spread over realisations that the study
    reports (1 σ on the limits, O(1) on ln B).
    """
    d, _ = reference
    grid_specs, analysis_specs = chunk_specs(CONFIG)
    spec = next(a for a in analysis_specs if a["injection"] == "injected")
    with np.load(d / "chunks" / "analysis" / f"{spec['key']}.npz") as z:
        res = {k: z[k] for k in z.files}
    events = {s: chunk_events(next(g for g in grid_specs if g["key"] == spec["grid_keys"][s]))
              for s in SOURCES}
    group = spec["groups"]["all"]
    fns = []
    for i, s in enumerate(SOURCES):
        model = load_source(s).model()

        def total_one(data, x, model=model, i=i):
            return profile_function(data, model, 1)(x)

        fns.append(jax.jit(lambda data, xs, fn=total_one: jax.lax.map(
            lambda x: fn(data, x), xs, batch_size=64)))
    num = CONFIG.quadrature_points
    for j, m in enumerate(CONFIG.models):
        kappa = group["kappa"][j]
        w = float(group["half_width"][j])
        for r in range(CONFIG.chunk_size):
            a, b = float(res["all/quad_low"][r, j]), float(res["all/quad_high"][r, j])
            for n in (num, 4 * num - 3):
                x = np.linspace(a, b, n)
                f = sum(np.asarray(fn(EventData(*(arr[r] for arr in events[s])),
                                      jnp.asarray(x * kappa[i])))
                        for i, (s, fn) in enumerate(zip(SOURCES, fns, strict=True)))
                exact = _exact_posterior(x, f, w)
                sigma = (exact["post_upper95"] - exact["post_lower95"]) / (2 * 1.645)
                for q in ("post_lower95", "post_median", "post_upper95"):
                    err = abs(res[f"all/{q}"][r, j] - exact[q]) / sigma
                    assert err < 0.01, (m, r, n, q, err)
                assert abs(res["all/log_evidence"][r, j] - exact["log_evidence"]) < 0.01, \
                    (m, r, n)
            # the posterior is resolved: its density at the pass-2 ends is negligible
            assert res["all/quad_edge_density"][r, j] < 1e-6 or math.isclose(abs(a), w) \
                or math.isclose(abs(b), w)
