"""Fault suite, silently wrong results: a number that is not a measurement is flagged.

On main three cases gave a wrong answer with exit 0: ``--realization K`` picked the K-th
realisation present rather than the one labelled K (see the arguments group), an absurd κ_* or
spectral index gave limits of ±0 or at the edge of the scan (see the cards group), and a result
at the edge of the scanned range was not always flagged. Here: a minimum or a limit at the edge
of the scan carries a ``WARNING`` note in the JSON (``notes``, ``minimum_at_scan_edge``) and in
the text output.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

GROUP = "silently wrong results"
pytestmark = pytest.mark.faults

GRB = "grb090510_lat"


@pytest.fixture(scope="module")
def grb10_csv(tmp_path_factory):
    """GRB 090510, boosted ×10, no lag."""
    from bayeslag.events import write_events
    from bayeslag.simulate import simulate

    folder = tmp_path_factory.mktemp("res-inputs")
    batch = simulate(51, GRB, "JP", 0.0, boost=10)
    return write_events(batch.event_list(0), folder / "grb.csv")


def test_limit_in_the_outermost_cell_is_flagged(grb10_csv):
    """With the scan narrowed so that λ_lim,high falls between the last two grid points, the
    result carries a WARNING naming λ_lim,high (the crossing is real, but the scan set it)."""
    from bayeslag.events import read_events
    from bayeslag.frequentist import lag_limits, mu_grid
    from bayeslag.likelihood import event_data
    from bayeslag.sources import load

    card = load(GRB)
    data = event_data(read_events(grb10_csv), card)
    full = lag_limits([(data, card)], "JP")
    assert not any(n.startswith("WARNING") for n in full.notes)
    mu_high = full.lambda_lim_high * full.kappa_star[0]
    g1 = np.asarray(mu_grid(card, 1, span=1.0))
    span = float(np.sqrt(mu_high / g1[-1] * mu_high / g1[-2]))  # between the last two points
    narrow = lag_limits([(data, card)], "JP", span=span)
    warnings = [n for n in narrow.notes if n.startswith("WARNING")]
    if narrow.lambda_lim_high is None:  # the crossing fell beyond the last point: unbounded
        assert any("unbounded" in n for n in narrow.notes)
    else:
        assert any("λ_lim,high" in n and "outermost cell" in n for n in warnings), narrow.notes
    assert full.lambda_lim_high is not None


def test_minimum_at_the_scan_edge_is_flagged_in_json_and_text(tmp_path, cli, monkeypatch):
    """Events with a clear lag (λ ≈ 24 s/TeV: arrival time rises with energy) analysed with
    a scan narrowed to a fiftieth of its width: the minimum sits on the scan's edge, and the
    JSON (``minimum_at_scan_edge``, a WARNING note) and the text both say so."""
    import functools

    import bayeslag.frequentist as freq
    from bayeslag.events import EventList, write_events
    from bayeslag.sources import load

    card = load(GRB)
    rng = np.random.default_rng(7)
    n = 400
    energy = np.exp(rng.uniform(np.log(card.e_min), np.log(card.e_max), n))
    frac = (energy - card.e_min) / (card.e_max - card.e_min)
    time = card.t_min + (card.t_max - card.t_min) * np.clip(
        0.02 + 0.96 * frac ** 0.2 + rng.normal(0, 0.005, n), 0.001, 0.999)
    path = write_events(EventList(time, energy), tmp_path / "edge.csv")
    args = ["limits", "--events", str(path), "--source", GRB, "--model", "JP"]
    wide = json.loads(cli(*args, "--json").ok().stdout)
    assert not wide["minimum_at_scan_edge"] and wide["lambda_min"] > 5
    monkeypatch.setattr(freq, "lag_limits", functools.partial(freq.lag_limits,
                                                              span=freq._GRID_SPAN / 50))
    doc = json.loads(cli(*args, "--json").ok().stdout)
    text = cli(*args).ok().stdout
    assert doc["minimum_at_scan_edge"] is True, doc
    assert any(x.startswith("WARNING") and "edge" in x for x in doc["notes"])
    assert "WARNING" in text and "edge of the scanned range" in text


def test_coverage_of_one_realisation_writes_null_not_nan(tmp_path, cli):
    """One realisation has no standard error: JSON ``null`` (on main: an error about NaN not
    being JSON compliant, after the work was done)."""
    out = tmp_path / "cov.json"
    doc = json.loads(cli("coverage", "--source", GRB, "--realizations", "1", "--json", "--out",
                         str(out)).ok().stdout)
    (row,) = doc["results"]
    assert row["lambda_min_sem"] is None
    assert json.loads(out.read_text())["results"][0]["lambda_min_sem"] is None
