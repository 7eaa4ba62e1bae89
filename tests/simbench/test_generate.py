"""`simbench generate` orchestration with a test-only source (tests/helpers/fakes.py): layout, seeds, splits,
resume after SIGKILL with byte equality, worker-count determinism, bad arguments, disk-space check.

The real MuJoCo pipeline is exercised in tests/simbench/test_generate_real.py.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401
import numpy as np
import pytest

from chronofuse.datasets import find_sequences, load_sequence
from chronofuse.errors import InputError
from chronofuse.io import BBOX_DTYPE, EventsReader, load_labels
from simbench.cli import main
from simbench.generate import generate_dataset, make_config, plan_jobs, sequence_seeds
from simbench.generate.plan import assign_splits, split_counts

from fakes import FAKE
from fakes import tiny_config as tiny
from procs import SIGINT_DEFAULT, children, kill_and_assert_workers_exit, wait_while_running


def seq_files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.name in ("events.h5", "labels.npy", "frames.h5")}


def test_seeds_and_splits():
    assert split_counts(32, (0.7, 0.15, 0.15)) == [22, 5, 5]
    assert split_counts(10, (1.0, 0.0, 0.0)) == [10, 0, 0]
    a = assign_splits(32, (0.7, 0.15, 0.15), seed=0)
    assert a == assign_splits(32, (0.7, 0.15, 0.15), seed=0) and a.count("val") == 5
    assert a != assign_splits(32, (0.7, 0.15, 0.15), seed=1)
    s0, s1 = sequence_seeds(0, 0), sequence_seeds(0, 1)
    assert s0 == sequence_seeds(0, 0) and s0 != s1 and s0["scene"] != s0["dvs"]
    jobs = plan_jobs(tiny())
    by_name: dict[str, set] = {}
    for j in jobs:
        by_name.setdefault(j.name, set()).add((j.scene_seed, j.dvs_seed, j.split))
    assert all(len(v) == 1 for v in by_name.values())  # same scene, DVS seed and split at every speed
    assert {j.speed_name for j in jobs} == {"speed_1x", "speed_1.5x"}


def test_layout(tmp_path):
    cfg = tiny(frames=True)
    out = tmp_path / "ds"
    rec = generate_dataset(cfg, out, source_factory=FAKE, progress=False)
    ds = json.loads((out / "dataset.json").read_text())
    assert ds == json.loads(json.dumps(rec))
    for key in ("generator", "config", "seeds", "splits", "class_map", "stats", "config_sha256"):
        assert key in ds
    assert ds["complete"] is True and ds["config"] == cfg.to_dict()
    assert ds["class_map"] == {"0": "drone", "1": "bird", "2": "insect"}
    assert "version" in ds["generator"] and "git_commit" in ds["generator"]
    assert sorted(sum(ds["splits"].values(), [])) == ["seq_0000", "seq_0001", "seq_0002"]
    seqs = find_sequences(out)
    assert len(seqs) == 6
    for seq in seqs:
        rel = seq.relative_to(out).parts
        assert rel[0] in ("speed_1x", "speed_1.5x") and rel[1] in ("train", "val", "test")
        assert rel[2] in ds["splits"][rel[1]]
        assert sorted(p.name for p in seq.iterdir()) == ["events.h5", "frames.h5", "labels.npy", "meta.json"]
        with h5py.File(seq / "events.h5") as f:
            for k, dt in (("x", "<u2"), ("y", "<u2"), ("t", "<i8"), ("p", "u1")):
                assert f["events"][k].dtype == np.dtype(dt)
            assert f["events/height"][()] == 32 and f["events/width"][()] == 40
            assert f["ms_to_idx"].dtype == np.uint64 and f["ms_to_idx"].shape == (201,)
            assert f["events/t"].id.get_create_plist().get_filter(0)[0] == 32001  # Blosc
            t = f["events/t"][()]
            assert t.size > 0 and np.all(np.diff(t) >= 0) and t[0] > 0 and t[-1] < 200_000
        lab = np.load(seq / "labels.npy")
        assert lab.dtype == BBOX_DTYPE and np.all(np.diff(lab["t"]) >= 0) and lab.size == 12
        with h5py.File(seq / "frames.h5") as f:
            assert f["frames"].dtype == np.uint8 and f["frames"].shape == (6, 32, 40, 3)
            assert f["t"][()].tolist() == [0, 33333, 66667, 100000, 133333, 166667]
        meta = json.loads((seq / "meta.json").read_text())
        for key in ("camera", "dvs", "objects", "speed", "duration_us", "label_hz", "seeds", "counts", "timings"):
            assert key in meta
        assert meta["speed"] == (1.5 if rel[0] == "speed_1.5x" else 1.0) and meta["duration_us"] == 200_000
        assert meta["dvs"]["preset"] == "noisy" and meta["counts"]["events"] == t.size
        assert set(meta["timings"]) >= {"render", "events", "labels", "io", "total"}
        with load_sequence(seq) as s:
            assert (s.height, s.width, s.duration_us) == (32, 40, 200_000)
    # the same sequence name is the same scene at both speeds: identical boxes at t=0, diverging later
    a = load_labels(next(out.glob("speed_1x/*/seq_0001")) / "labels.npy")
    b = load_labels(next(out.glob("speed_1.5x/*/seq_0001")) / "labels.npy")
    assert a["x"][0] == b["x"][0] and a["x"][5] != b["x"][5]


def _generate_script(cfg: dict, out: Path, source: str, workers: int = 1) -> str:
    """A child's script: `generate_dataset` of ``tiny_config(**cfg)`` into `out` with the named fake source."""
    return (f"{SIGINT_DEFAULT}from fakes import tiny_config; from simbench.generate import generate_dataset; "
            f"generate_dataset(tiny_config(**{cfg!r}), {str(out)!r}, workers={workers}, "
            f"source_factory={source!r}, progress=False)")


def _sequences_done(out: Path) -> int:
    """Finished sequences under `out` while a generator writes there (0 while a folder is renamed mid-walk)."""
    try:
        return len(find_sequences(out)) if out.exists() else 0
    except FileNotFoundError:  # a temporary sequence folder was renamed into place while the tree was walked
        return 0


def test_resume_after_sigkill_is_byte_identical(tmp_path, python_process):
    cfg = dict(speeds=[1, 2], sequences=3, duration_s=0.4)
    ref = tmp_path / "ref"
    generate_dataset(tiny(**cfg), ref, source_factory=FAKE, progress=False)
    out = tmp_path / "killed"
    proc = python_process(_generate_script(cfg, out, "fakes:slow_fake_source"))
    # a loaded machine (nice 19 next to a training run) is slow to get there
    wait_while_running(proc, lambda: _sequences_done(out) >= 2, timeout_s=180, interval_s=0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    done = find_sequences(out)
    assert 2 <= len(done) < 6
    partial = list(out.rglob(".tmp-*"))
    before = {str(p.relative_to(out)): (p / "events.h5").read_bytes() for p in done}
    assert json.loads((out / "dataset.json").read_text())["complete"] is False
    generate_dataset(tiny(**cfg), out, source_factory=FAKE, progress=False)
    assert not list(out.rglob(".tmp-*")) and (partial or True)
    for rel, data in before.items():  # completed sequences were kept, not redone
        assert (out / rel / "events.h5").read_bytes() == data
    assert seq_files(out) == seq_files(ref)
    assert json.loads((out / "dataset.json").read_text())["complete"] is True


def test_workers_are_byte_identical(tmp_path):
    cfg = tiny(speeds=[2], sequences=2)
    generate_dataset(cfg, tmp_path / "w1", workers=1, source_factory=FAKE, progress=False)
    generate_dataset(cfg, tmp_path / "w2", workers=2, source_factory=FAKE, progress=False)
    a, b = seq_files(tmp_path / "w1"), seq_files(tmp_path / "w2")
    assert len(a) == 4 and a == b


def test_rerun_skips_complete(tmp_path):
    out = tmp_path / "ds"
    generate_dataset(tiny(), out, source_factory=FAKE, progress=False)
    mtimes = {p: p.stat().st_mtime_ns for p in out.rglob("events.h5")}
    generate_dataset(tiny(), out, source_factory=FAKE, progress=False)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("events.h5")} == mtimes


BASE = ["generate", "--scene", "mixed", "--speeds", "1", "--sequences", "1", "--duration", "0.1",
        "--resolution", "40x32", "--no-progress"]


@pytest.mark.parametrize("bad", [
    ["--speeds", "0"], ["--speeds", "-2"], ["--speeds", "1", "1.0"], ["--scene", "no_such_scene"],
    ["--resolution", "320by240"], ["--resolution", "0x240"], ["--splits", "0.5", "0.3", "0.3"],
    ["--splits", "1.2", "-0.1", "-0.1"], ["--sequences", "0"], ["--duration", "0"], ["--workers", "0"],
    ["--label-hz", "0"], ["--lambda-px", "-1"], ["--lambda-max-px", "0"],
])
def test_bad_arguments_exit_2(tmp_path, capsys, bad):
    out = tmp_path / "ds"
    rc = main(BASE + bad + ["--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "error" in err[0]
    assert not out.exists()


def test_different_config_refused(tmp_path, capsys):
    out = tmp_path / "ds"
    generate_dataset(make_config("mixed", [1], 1, 0.1, [1, 0, 0], "40x32", 0), out, source_factory=FAKE,
                     progress=False)
    before = {str(p): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    rc = main(BASE + ["--splits", "1", "0", "0", "--seed", "1", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "different config" in err[0] and "seed" in err[0]
    assert {str(p): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert main(BASE + ["--out", str(other)]) == 2
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]
    capsys.readouterr()


def test_other_generation_refused(tmp_path, capsys):
    """A dataset begun by generation 1 (its dataset.json records no generation) is not resumed by generation 2:
    exit 2, one line naming both generations and what to do, nothing touched."""
    out = tmp_path / "ds"
    cfg = make_config("mixed", [1], 1, 0.1, [1, 0, 0], "40x32", 0)
    generate_dataset(cfg, out, source_factory=FAKE, progress=False)
    ds = json.loads((out / "dataset.json").read_text())
    assert ds["generator"]["generation"] == 2
    seq = next(out.rglob("meta.json"))
    assert json.loads(seq.read_text())["generator"]["generation"] == 2
    ds["generator"] = {"name": "simbench generate", "version": "0.1.0", "git_commit": None}  # as generation 1
    (out / "dataset.json").write_text(json.dumps(ds))
    before = {str(p): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    rc = main(BASE + ["--splits", "1", "0", "0", "--seed", "0", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "generation 1" in err[0] and "generation 2" in err[0] and "new --out" in err[0]
    assert {str(p): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_lambda_scaling():
    """λ at speed k: min(λ k, cap) with the default speed scaling, λ with "fixed"; recorded per sequence."""
    cfg = tiny()
    assert [cfg.lambda_at(k) for k in (0.5, 1, 2, 4, 8)] == [0.5, 1.0, 2.0, 4.0, 4.0]
    fixed = tiny(lambda_scaling="fixed")
    assert [fixed.lambda_at(k) for k in (0.5, 4)] == [1.0, 1.0]
    assert cfg.digest() != fixed.digest()
    with pytest.raises(InputError, match="lambda scaling"):
        tiny(lambda_scaling="quadratic")


def test_disk_space_check(tmp_path, monkeypatch):
    import shutil as _shutil

    import simbench.generate.diskspace as dsk
    real = _shutil.disk_usage
    monkeypatch.setattr(dsk.shutil, "disk_usage", lambda p: real(p)._replace(free=1000))
    with pytest.raises(InputError, match="free disk space"):
        generate_dataset(tiny(), tmp_path / "ds", source_factory=FAKE, progress=False)
    assert not (tmp_path / "ds").exists()
    jobs = plan_jobs(tiny(resolution="320x240", duration_s=10, speeds=[1, 4]))
    est = dsk.estimate_bytes(jobs)
    slow, fast = dsk.estimate_job_bytes(jobs[0]), dsk.estimate_job_bytes(jobs[1])
    assert est == sum(dsk.estimate_job_bytes(j) for j in jobs) and fast > slow > 0


def test_progress_bar_reports_rate(tmp_path, capsys):
    generate_dataset(tiny(sequences=1, speeds=[1]), tmp_path / "ds", source_factory=FAKE, progress=True)
    err = capsys.readouterr().err
    assert "sim s/wall s" in err and "1/1" in err


def test_events_readable_via_reader(tmp_path):
    out = tmp_path / "ds"
    generate_dataset(tiny(sequences=1, speeds=[1]), out, source_factory=FAKE, progress=False)
    seq = find_sequences(out)[0]
    with EventsReader(seq / "events.h5") as r:
        ev = r.read_all()
        assert r.duration_us == 200_000
    assert set(np.unique(ev["p"]).tolist()) <= {0, 1} and ev["x"].max() < 40 and ev["y"].max() < 32


def test_sigint_keeps_complete_and_cleans_partial(tmp_path, python_process):
    out = tmp_path / "ds"
    cfg = dict(speeds=[1], sequences=3, duration_s=0.4)
    # the blocking source completes seq 0 and then waits inside seq 1 until interrupted: no race under load
    proc = python_process(_generate_script(cfg, out, "fakes:blocking_fake_source"), stderr=subprocess.DEVNULL)
    wait_while_running(proc, lambda: _sequences_done(out) >= 1 and bool(list(out.rglob(".tmp-*"))), timeout_s=120)
    assert len(find_sequences(out)) == 1  # one complete, the next in progress
    proc.send_signal(signal.SIGINT)
    assert proc.wait(30) != 0
    done = find_sequences(out)
    assert len(done) == 1
    assert not list(out.rglob(".tmp-*"))  # the interrupted sequence's temporary folder was removed
    for d in done:
        assert load_labels(d / "labels.npy").size > 0


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_pool_workers_exit_when_parent_is_sigkilled(tmp_path, python_process):
    """kill -9 of a `--workers 2` run: both pool workers and the resource tracker are gone within a few seconds
    (none idles on with parent pid 1, sharing the output folder with a resumed run)."""
    out = tmp_path / "ds"
    cfg = dict(speeds=[1, 2], sequences=3, duration_s=2.0)
    proc = python_process(_generate_script(cfg, out, "fakes:slow_fake_source", workers=2), stderr=subprocess.DEVNULL)
    kids: set[int] = set()

    def busy() -> bool:  # 2 workers busy + the resource tracker
        kids.clear()
        kids.update(children(proc.pid))
        return len(list(out.rglob(".tmp-*"))) >= 2 and len(kids) >= 3
    wait_while_running(proc, busy, timeout_s=90)
    assert len(kids) >= 3, kids
    kill_and_assert_workers_exit(proc, kids)
    # the folder resumes cleanly afterwards
    generate_dataset(tiny(**cfg), out, workers=2, source_factory=FAKE, progress=False)
    assert not list(out.rglob(".tmp-*")) and len(find_sequences(out)) == 6
