"""Shared names, paths and fixtures of the test suite.

The test folders mirror the package (``tests/events`` tests ``bayeslag.events``, ...). What more
than one file needs lives here:

* names: the four source cards (``GRB``, ``GRB19``, ``MKN``, ``PKS``, ``CARDS``), the repository
  paths (``REPO_ROOT``, ``MODELS_DIR``, ``NOTEBOOKS_DIR``) and the data folder ``DATA_DIR``
  (``$BAYESLAG_DATA_DIR``, default ``../shared/data`` beside the repository);
* the statistical constants several files share (``NSIG``, ``KS_P_MIN``) and the short NUTS
  settings of the smoke tests (``FAST_NUTS``);
* :func:`simulated_batch` / :func:`simulated_events`: a simulated batch of a card (the
  ``SimulatedBatch`` / the ``EventData`` of its first realisation), simulated once per process
  for each (source, seed, λ, model, boost, realisations) however many files ask for it;
* fixtures: ``data_dir`` / ``hess_dir`` (skip cleanly, with the reason, when the files are
  absent) and the session-wide simulated event sets that several files analyse
  (``grb_lag6``, ``grb_lag60``);
* the pytest-xdist work units (``pytest_collection_modifyitems``, at the end).

Test files import the names with ``from conftest import ...`` (``tests/`` is on ``sys.path``
through pytest's default ``prepend`` import mode, as the folder of this conftest).
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIR = REPO_ROOT / "bayeslag"
MODELS_DIR = REPO_ROOT / "models"
NOTEBOOKS_DIR = REPO_ROOT / "notebooks"
DATA_DIR = Path(os.environ.get("BAYESLAG_DATA_DIR", REPO_ROOT.parent / "shared" / "data"))

# The CLI's persistent compilation cache stays off in the suite (in-process main() calls and
# the subprocesses that inherit this), so that tests write nothing into the user's cache
# folder and every run compiles what it tests; tests/cli/test_compilation_cache.py turns it on.
os.environ.setdefault("BAYESLAG_NO_CACHE", "1")

GRB = "grb090510_lat"
GRB19 = "grb190114c_magic"
MKN = "mkn501_magic2005"
PKS = "pks2155_hess2006"
#: the built-in source cards, in the order of bayeslag.sources.available_sources()
CARDS = [GRB, GRB19, MKN, PKS]
#: the six lag-redshift models of the paper (arXiv:2412.16048)
PAPER_CARDS = ("JP", "SpaM", "RekaP", "CInd", "DSR1", "DSR2")

#: Monte Carlo standard errors (or stated errors) allowed in a stochastic comparison:
#: a 4-σ check fails with probability ≈ 6e-5 for a correct implementation
NSIG = 4.0
#: p-value threshold of a KS / χ² test: false-failure rate 0.1 % per check
KS_P_MIN = 1e-3

#: short NUTS runs of the smoke tests (2 chains × 100 draws after 150 warm-up steps); the
#: same settings everywhere, so that one compiled sampler per model serves every file
FAST_NUTS = dict(num_warmup=150, num_samples=100, num_chains=2, chain_method="sequential")


def event_data(batch, i: int = 0):
    """Realisation ``i`` of a :class:`bayeslag.simulate.SimulatedBatch` as ``EventData``."""
    import jax.numpy as jnp

    from bayeslag.likelihood import EventData

    return EventData(jnp.asarray(batch.time[i]), jnp.asarray(batch.energy[i]),
                     jnp.asarray(batch.mask[i]))


@functools.cache
def simulated_batch(source: str, seed: int, lam: float = 0.0, model: str = "JP",
                    boost: float = 1.0, num_realizations: int = 1):
    """``simulate(seed, source, model, lam, boost=boost, num_realizations=...)``, simulated
    once per process for each set of arguments. Shared: read it, do not modify its arrays."""
    from bayeslag.simulate import simulate

    return simulate(seed, source, model, lam, boost=boost, num_realizations=num_realizations)


def simulated_events(source: str, seed: int, lam: float = 0.0, model: str = "JP",
                     boost: float = 1.0):
    """``EventData`` of :func:`simulated_batch` (the same arguments), simulated once per
    process (EventData holds immutable JAX arrays, so sharing it is safe)."""
    return event_data(simulated_batch(source, seed, lam, model, boost))


# ----------------------------------------------------------------------------------------------
# data folder


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """``$BAYESLAG_DATA_DIR`` (default ``../shared/data``); skips when it does not exist."""
    if not DATA_DIR.is_dir():
        pytest.skip(f"data folder {DATA_DIR} not found; set BAYESLAG_DATA_DIR")
    return DATA_DIR


@pytest.fixture(scope="session")
def hess_dir(data_dir) -> Path:
    """The H.E.S.S. DL3 DR1 run files of PKS 2155-304; skips when the folder is absent."""
    path = data_dir / "hess-dl3-dr1-pks2155" / "data"
    if not path.is_dir():
        pytest.skip(f"H.E.S.S. DL3 DR1 folder {path} not found; set BAYESLAG_DATA_DIR")
    return path


# ----------------------------------------------------------------------------------------------
# simulated event sets analysed by several files


@pytest.fixture(scope="session")
def grb_lag6():
    """GRB 090510 (60 events), JP lag λ = 6 s/TeV injected, seed 31: the data of the NUTS and
    evidence checks (tests/inference, tests/evidence)."""
    return simulated_events(GRB, 31, 6.0)


@pytest.fixture(scope="session")
def grb_lag60():
    """GRB 090510 (60 events), a strong JP lag λ = 60 s/TeV (≈ 4 posterior σ), seed 41: the data
    of the model comparison (tests/compare)."""
    return simulated_events(GRB, 41, 60.0)


# ----------------------------------------------------------------------------------------------
# pytest-xdist: work units and their order

#: Work units under ``--dist loadgroup`` (pyproject.toml): the tests of one unit run in one
#: worker, in file order, so a module's fixtures are built once and the unit's files share
#: what they compile (the same sources, models and shapes: the limits scans of the CLI, the
#: golden outputs and the frequentist tests; the NUTS chains of inference/ and the fit command;
#: the evidence functions of evidence/, compare/ and the compare command). Each notebook
#: execution is a unit of its own (it runs in its own kernel). First match wins; the rest is
#: grouped by folder.
_UNITS = (
    ("notebooks/test_notebooks.py::test_notebook_executes[compare]", "notebook-compare"),
    ("notebooks/test_notebooks.py::test_notebook_executes[posterior]", "notebook-posterior"),
    ("cli/test_cli.py", "limits"),
    ("cli/test_cli_golden.py", "limits"),
    ("cli/test_cli_limits_many.py", "limits"),
    ("likelihood/test_profile_warnings.py", "profile-warnings"),
    ("likelihood/", "limits"),
    ("cli/test_cli_fit.py", "nuts"),
    ("inference/", "nuts"),
    ("cli/test_cli_compare.py", "evidence"),
    ("compare/", "evidence"),
    ("evidence/", "evidence"),
    # the fault suite (-m faults): subprocess-heavy files apart, so that two workers share it
    ("faults/test_interrupt.py", "faults-interrupt"),
    ("faults/test_study.py", "faults-study"),
    ("faults/test_filesystem.py", "faults-folders"),
    ("faults/test_outputs.py", "faults-folders"),
)

#: Seconds per unit in a two-worker run on the 2-core machine; the units are handed out most
#: expensive first, so that the workers finish together (greedy longest-first). Only the order
#: depends on these numbers; units not listed come last.
_UNIT_COST = {
    "limits": 158,
    "nuts": 109,
    "notebook-compare": 95,
    "study": 75,
    "evidence": 73,
    "notebook-posterior": 25,
    "physics": 14,
    "sources": 14,
    "irf": 45,
    "profile-warnings": 20,
    "building": 40,
    "workflows": 25,
    "numpyro_models": 45,
    "simulate": 10,
    "report": 15,
    "faults-interrupt": 110,
    "faults-study": 90,
    "faults-folders": 80,
    "faults": 50,
}


def _work_unit(item: pytest.Item) -> str:
    rel = Path(str(item.path)).resolve().relative_to(Path(__file__).resolve().parent)
    nodeid = f"{rel.as_posix()}::{item.name}"
    for prefix, unit in _UNITS:
        if nodeid.startswith(prefix):
            return unit
    return rel.parts[0] if len(rel.parts) > 1 else rel.as_posix()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under xdist: mark each test with its work unit (``xdist_group``) and sort the units,
    most expensive first, keeping each unit's tests together and in collection order. A run
    in one process (``-n 0``) keeps the collection order."""
    if not hasattr(config, "workerinput"):
        return
    units = {id(item): _work_unit(item) for item in items}
    for item in items:
        item.add_marker(pytest.mark.xdist_group(units[id(item)]))
    first: dict[str, int] = {}
    for i, item in enumerate(items):
        first.setdefault(units[id(item)], i)
    items.sort(key=lambda it: (-_UNIT_COST.get(units[id(it)], 0), first[units[id(it)]]))


# ----------------------------------------------------------------------------------------------
# hypothesis: a fixed example stream in CI (CI=true), so that a property test cannot fail by
# the luck of the draw there; locally every run explores new examples (hypothesis' default).
def _hypothesis_profile() -> None:
    from hypothesis import settings

    settings.register_profile("ci", derandomize=True, database=None)
    if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
        settings.load_profile("ci")


_hypothesis_profile()
