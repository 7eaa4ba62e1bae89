"""The interception benchmark's target verdicts (`simbench.envs.bench_report.evaluate_targets`) on constructed
episode lists whose answers are known."""

import numpy as np
import pytest

from chronofuse.errors import InputError
from simbench.envs.bench_report import evaluate_targets, format_table, format_targets, paired_ratio


def _eps(caps):
    return [{"capture": bool(c)} for c in caps]


def _by_id(targets):
    return {t["id"]: t for t in targets}


def test_paired_ratio_point_and_interval():
    a = np.array([1, 1, 1, 0, 1, 1, 0, 1], bool)
    b = np.ones(8, bool)
    r = paired_ratio(a, b)
    assert r["ratio"] == pytest.approx(6 / 8)
    assert r["ci95"][0] <= 0.75 <= r["ci95"][1] <= 1.0
    assert paired_ratio(b, b)["ci95"] == [1.0, 1.0]
    with pytest.raises(InputError):
        paired_ratio(a, np.zeros(8, bool))


def test_targets_met_and_missed():
    n = 20
    per = {}
    for k in (1, 2, 4):
        per[f"gt-delayed@{k}x"] = _eps([1] * n)
        per[f"gt-delayed-ego-kalman@{k}x"] = _eps([1] * n)
        per[f"rvt@{k}x"] = _eps([1] * 10 + [0] * 10)
        per[f"chronofuse@{k}x"] = _eps([1] * 17 + [0] * 3)   # +0.35 over RVT everywhere, only ever more captures
    t = _by_id(evaluate_targets(per, [1.0, 2.0, 4.0]))
    assert t["learned-vs-oracle"]["met"] and t["learned-vs-oracle"]["evidence"][0]["agent"] == "chronofuse"
    assert t["learned-vs-oracle"]["evidence"][0]["ratio"] == pytest.approx(0.85)
    assert t["chronofuse-vs-rvt"]["met"]
    assert [e["difference"] for e in t["chronofuse-vs-rvt"]["evidence"]] == pytest.approx([0.35] * 3)
    assert t["ego-kalman-vs-delayed"]["met"]
    # ChronoFuse better at 1x and 2x but tied at 4x: not beyond the interval at the highest speed
    per["chronofuse@4x"] = per["rvt@4x"]
    assert not _by_id(evaluate_targets(per, [1.0, 2.0, 4.0]))["chronofuse-vs-rvt"]["met"]
    # the ego-aware Kalman losing one episode at 2x misses its target; the best learned at 0.5 misses its own
    per["gt-delayed-ego-kalman@2x"] = _eps([1] * (n - 1) + [0])
    per["chronofuse@1x"] = per["rvt@1x"]
    t = _by_id(evaluate_targets(per, [1.0, 2.0, 4.0]))
    assert not t["ego-kalman-vs-delayed"]["met"]
    assert not t["learned-vs-oracle"]["met"] and t["learned-vs-oracle"]["evidence"][0]["agent"] == "rvt"
    text = format_targets(list(t.values()))
    assert text.count("**missed**") == 3 and "rvt / gt-delayed at 1x = 0.50" in text


def test_targets_only_for_agents_that_ran():
    per = {"gt@1x": _eps([1, 1]), "gt-delayed@1x": _eps([1, 0])}
    assert evaluate_targets(per, [1.0]) == []
    rows = [{"agent": "gt", "speed": 1.0, "episodes": 2, "captures": 2, "capture_rate": 1.0, "capture_ci95": [0.3, 1.0],
             "mean_time_to_intercept_s": 2.0, "median_miss_distance_m": 0.1, "crash_rate": 0.0,
             "box_side_px": {"median": 10.0, "p10": 8.0, "p90": 12.0}, "in_view_fraction": 1.0}]
    assert "Targets" not in format_table(rows, None, [])
