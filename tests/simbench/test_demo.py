"""`simbench demo`: runs end to end on a tiny size, writes readable outputs, rejects bad arguments (exit 2)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from chronofuse.io import EVENT_DTYPE, EventsReader
from chronofuse.viz import BACKGROUND_BGR, OFF_BGR, ON_BGR
from simbench.cli import main


def _run(out, *extra):
    """Exit code of `simbench demo` (argparse errors leave through SystemExit, as from the console script)."""
    try:
        return main(["demo", "--out", str(out), "--duration", "0.06", "--resolution", "48x32", "--seed", "3",
                     *extra])
    except SystemExit as exc:
        return exc.code


def test_demo_writes_events_png_and_summary(tmp_path, capsys):
    assert _run(tmp_path / "a", "--dvs", "noisy") == 0
    assert "events:" in capsys.readouterr().out
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["resolution"] == [48, 32] and s["dvs_preset"] == "noisy" and s["frames"] == 61
    assert s["events"] > 0 and s["events_on"] + s["events_off"] == s["events"]
    with EventsReader(tmp_path / "a" / "events.h5") as r:
        ev = r.read_all()
        assert (r.width, r.height) == (48, 32)
    assert ev.dtype == EVENT_DTYPE and ev.size == s["events"]
    assert np.all(np.diff(ev["t"]) >= 0) and ev["t"].max() <= s["duration_us"]
    assert int(np.count_nonzero(ev["p"])) == s["events_on"]
    img = cv2.imread(str(tmp_path / "a" / "event_frame.png"))
    assert img.shape == (32, 48, 3)
    drawn = np.all(img == ON_BGR, axis=-1) | np.all(img == OFF_BGR, axis=-1)
    assert np.any(drawn) and np.all(drawn | np.all(img == BACKGROUND_BGR, axis=-1))  # events on the background


def test_demo_is_deterministic(tmp_path):
    assert _run(tmp_path / "a") == 0 and _run(tmp_path / "b") == 0
    with EventsReader(tmp_path / "a" / "events.h5") as ra, EventsReader(tmp_path / "b" / "events.h5") as rb:
        assert np.array_equal(ra.read_all(), rb.read_all())


@pytest.mark.parametrize("bad", [["--resolution", "48by32"], ["--resolution", "2x2"], ["--dvs", "fancy"],
                                 ["--duration", "-1"], ["--duration", "nan"], ["--frame-ms", "0"], ["--seed", "x"],
                                 ["--frame-ms", "fast"]])
def test_demo_bad_arguments_exit_2(tmp_path, capsys, bad):
    assert _run(tmp_path / "c", *bad) == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err

