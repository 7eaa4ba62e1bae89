"""The full preset's targets section of ``table.md`` and ``simbench robustness --table-only``."""

import json

from simbench.cli import main
from simbench.study.report import TARGETS, table_md

SPEEDS = [1.0, 4.0]


def _record(preset: str = "full") -> dict:
    """A hand-made study record: zero-delay RVT 42 / 30 (met at 1×), ChronoFuse_Mix / RVT_Mix = 1.2 (missed)."""
    sap = {"rvt_1x@0": (42.0, 30.0), "rvt_1x": (20.0, 10.0), "rvt_1x+kalman": (25.0, 9.0),
           "chronofuse_1x": (33.0, 12.0), "rvt_mix": (20.0, 10.0), "chronofuse_mix": (24.0, 12.0)}
    rows = {k: {str(s): {"sAP": v, "sAP50": v, "sAP75": v} for s, v in zip(SPEEDS, vals)} for k, vals in sap.items()}
    diff = {"1.0": {"mean": 8.0, "ci": [2.0, 14.0]}, "4.0": {"mean": 3.0, "ci": [1.0, 5.0]},
            "avg": {"mean": 5.5, "ci": [-0.5, 11.0]}}
    unc = {"resamples": 100, "rows": {"rvt_1x@0": {"1.0": [40.5, 45.0]}},
           "differences": {"ChronoFuse_1x − (RVT_1x + Kalman)": {"a": "chronofuse_1x", "b": "rvt_1x+kalman", **diff}},
           "recovery": {"chronofuse_1x": {"1.0": [0.4, 0.8]}}, "ratio_mix": [1.1, 1.3]}
    meta = {"preset": preset, "scene": "study", "resolution": "192x128", "size": "nano", "horizon_ms": 33.333,
            "hardware": "test", "command": "simbench robustness", "test_sequences": 2}
    return {"rows": rows, "speeds": SPEEDS, "meta": meta, "uncertainty": unc}


def _target_rows(text: str) -> dict[str, str]:
    section = text.split("## Targets", 1)[1]
    return {line.split(" | ")[0].lstrip("| "): line.rstrip(" |").split(" | ")[-1]
            for line in section.splitlines() if line.startswith("| ") and not line.startswith("| Target")}


def test_targets_give_verdicts_from_the_record():
    r = _record()
    got = _target_rows(table_md(r["rows"], r["speeds"], r["meta"], r["uncertainty"]))
    assert set(got) == {t[0] for t in TARGETS}
    assert got["zero-delay RVT_1x ≥ 40 sAP at 1×"] == "met"
    # difference: met only when the whole interval lies above 0
    assert got["ChronoFuse_1x − (RVT_1x + Kalman) > 0 beyond its interval at 1×"] == "met"
    assert got["ChronoFuse_1x − (RVT_1x + Kalman) > 0 beyond its interval on Avg"] == "missed"
    # recovery (33 − 20) / (42 − 20) = 0.59 ≥ 0.5, but its interval reaches below 0.5
    assert got["ChronoFuse_1x recovers ≥ 50 % of the 1× latency loss"] == "met (the interval spans the threshold)"
    assert got["ChronoFuse_Mix / RVT_Mix ≥ 1.5 on Avg"] == "missed"  # 18 / 15 = 1.2
    assert got["ChronoFuse_1x − ChronoFuse_1x@no-past > 0 beyond its interval on Avg"] == "not measured"


def test_only_the_full_preset_has_targets():
    r = _record("quick")
    assert "## Targets" not in table_md(r["rows"], r["speeds"], r["meta"], r["uncertainty"])


def test_table_only_rewrites_the_table_from_the_record(tmp_path, capsys):
    r = _record()
    (tmp_path / "results.json").write_text(json.dumps(r))
    (tmp_path / "table.md").write_text("stale\n")
    assert main(["robustness", "--preset", "full", "--table-only", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "table.md").read_text() == table_md(r["rows"], r["speeds"], r["meta"], r["uncertainty"])
    capsys.readouterr()
    (tmp_path / "results.json").write_text("{not json")
    assert main(["robustness", "--preset", "full", "--table-only", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "results.json" in err[0] and "not a study record" in err[0]
    assert (tmp_path / "table.md").read_text() == table_md(r["rows"], r["speeds"], r["meta"], r["uncertainty"])
