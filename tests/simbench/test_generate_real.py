"""`simbench generate` end to end with the real MuJoCo renderer and DVS simulator at a tiny size, serial and as
Ray tasks on a local instance (num_cpus=1): both runs must give byte-identical events.h5 and labels.npy."""

from __future__ import annotations

import json

import numpy as np
import pytest

from chronofuse.datasets import find_sequences, load_sequence
from chronofuse.io import BBOX_DTYPE
from simbench.cli import main


def files(root):
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.name in ("events.h5", "labels.npy")}


ARGS = ["generate", "--scene", "mixed", "--speeds", "2", "--sequences", "1", "--duration", "0.2",
        "--resolution", "64x48", "--seed", "3", "--dvs", "realistic", "--splits", "1", "0", "0", "--no-progress"]


@pytest.mark.slow
def test_real_pipeline_serial_and_ray(tmp_path, capsys):
    a, b = tmp_path / "serial", tmp_path / "ray"
    assert main(ARGS + ["--out", str(a)]) == 0
    seqs = find_sequences(a)
    assert [s.relative_to(a).as_posix() for s in seqs] == ["speed_2x/train/seq_0000"]
    meta = json.loads((seqs[0] / "meta.json").read_text())
    assert meta["camera"]["intrinsics"] and meta["objects"] and meta["dvs"]["preset"] == "realistic"
    assert meta["counts"]["events"] > 0 and meta["counts"]["renders"] > 2
    with load_sequence(seqs[0]) as s:
        ev = s.read_events(0, s.duration_us)
        assert (s.width, s.height, s.duration_us) == (64, 48, 200_000)
        assert ev.size == meta["counts"]["events"] and np.all(np.diff(ev["t"]) >= 0)
        assert s.labels.dtype == BBOX_DTYPE and s.labels.size == meta["counts"]["boxes"]
    assert main(ARGS + ["--out", str(b), "--ray"]) == 0
    capsys.readouterr()
    fa, fb = files(a), files(b)
    assert len(fa) == 2 and fa == fb
