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
