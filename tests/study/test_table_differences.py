"""``table_differences``: the guard that compares a new study run with results/paper."""

from __future__ import annotations

import copy
import json
import math

from bayeslag.study.tables import table_differences

from conftest import REPO_ROOT

COMMITTED = REPO_ROOT / "results" / "paper" / "tables" / "study_summary.json"


def test_committed_table_agrees_with_itself_and_a_perturbation_is_named():
    rows = json.loads(COMMITTED.read_text())["rows"]
    assert table_differences(rows, copy.deepcopy(rows)) == []
    changed = copy.deepcopy(rows)
    key = next(k for k, v in changed[3].items() if isinstance(v, float) and math.isfinite(v)
               and abs(v) > 1.0)
    changed[3][key] *= 1.0 + 1e-3  # 10 × the default rtol
    diffs = table_differences(changed, rows)
    assert len(diffs) == 1 and diffs[0].startswith(f"[3].{key}: ")
    changed[3][key] = rows[3][key] * (1.0 + 5e-5)  # inside rtol 1e-4
    assert table_differences(changed, rows) == []


def test_rules():
    assert table_differences({"a": math.nan, "b": math.inf}, {"a": math.nan, "b": math.inf}) == []
    assert table_differences({"a": 1e-7}, {"a": 0.0}) == []  # atol 1e-6 near zero
    assert table_differences({"a": 1e-5}, {"a": 0.0}) == ["a: 1e-05 != 0.0"]
    assert table_differences({"a": 1.0}, {"a": math.nan}) == ["a: 1.0 != nan"]
    assert table_differences({"a": 1}, {"b": 1}) == ["a: only in new", "b: only in old"]
    assert table_differences([1, 2], [1]) == [": 2 entries != 1"]
    assert table_differences({"m": "JP", "ok": True}, {"m": "DSR2", "ok": 1}) == [
        "m: 'JP' != 'DSR2'", "ok: True != 1"]


def test_spread_tolerance_uses_the_rows_own_spread_over_realisations():
    """spread_tol: a summary of a per-realisation quantity may move by spread_tol × half its
    16–84 % spread (σ over realisations), no more; other numbers keep rtol/atol."""
    old = {"x_q16": -2.0, "x_median": 0.5, "x_q84": 2.0, "n": 1000.0}  # half-spread 2
    inside = {**old, "x_median": 0.5 + 0.015}  # 0.0075 σ; 3 % relative: beyond rtol alone
    beyond = {**old, "x_median": 0.5 + 0.03}  # 0.015 σ
    assert table_differences(inside, old) == ["x_median: 0.515 != 0.5"]
    assert table_differences(inside, old, spread_tol=0.01) == []
    assert table_differences(beyond, old, spread_tol=0.01) == ["x_median: 0.53 != 0.5"]
    assert table_differences({**old, "n": 1000.5}, old, spread_tol=0.01) == [
        "n: 1000.5 != 1000.0"]  # not a summary: no spread allowance
    nan_spread = {**old, "x_q84": math.nan}
    assert table_differences({**nan_spread, "x_median": 0.515}, nan_spread, spread_tol=0.01) \
        == ["x_median: 0.515 != 0.5"]


def test_check_script_compares_displayed_numbers_to_their_last_digit():
    import sys

    sys.path.insert(0, str(REPO_ROOT / "benchmarks"))
    try:
        from check_paper_tables import check_differences
    finally:
        sys.path.pop(0)
    row = {"figure": "Fig. 4", "ours": "SpaM 0.75, DSR1 1.74", "agrees": True}
    assert check_differences([{**row, "ours": "SpaM 0.75, DSR1 1.73"}], [row], 1e-4) == []
    assert check_differences([{**row, "ours": "SpaM 0.75, DSR1 1.71"}], [row], 1e-4) == [
        "[0].ours: 'SpaM 0.75, DSR1 1.71' != 'SpaM 0.75, DSR1 1.74'"]
    assert check_differences([{**row, "agrees": False}], [row], 1e-4) == [
        "[0].agrees: False != True"]
    assert check_differences([{**row, "ours": 14.7421}], [{**row, "ours": 14.7422}], 1e-4) == []
    assert check_differences([{**row, "ours": 14.8}], [{**row, "ours": 14.7422}], 1e-4) != []
