"""`simbench intercept-bench`: outputs, skipping learned agents without checkpoints, learned (untrained) RVT and
ChronoFuse checkpoints through the ModelDetector / KalmanDetector / EgoReprojectDetector adapters, bad
arguments."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from chronofuse.runconfig import TrainConfig
from simbench.cli import main

from procs import SIGINT_DEFAULT, children, kill_and_assert_workers_exit, wait_while_running


def test_bench_oracles_and_skip(tmp_path, capsys):
    out = tmp_path / "res"
    rc = main(["intercept-bench", "--episodes", "2", "--speeds", "1", "4", "--agents", "gt", "gt-delayed-kalman",
               "chronofuse", "--out", str(out), "--duration", "1.0"])
    assert rc == 0
    cap = capsys.readouterr()
    assert "skipping chronofuse" in cap.err
    res = json.loads((out / "results.json").read_text())
    assert [(r["agent"], r["speed"]) for r in res["rows"]] == [("gt", 1.0), ("gt", 4.0), ("gt-delayed-kalman", 1.0),
                                                               ("gt-delayed-kalman", 4.0)]
    for key, eps in res["episodes"].items():
        assert len(eps) == 2
        row = next(r for r in res["rows"] if f"{r['agent']}@{r['speed']:g}x" == key)
        assert row["capture_rate"] == pytest.approx(sum(e["capture"] for e in eps) / 2)
    table = (out / "table.md").read_text()
    # the capture matrix (one row per agent) and the per-agent-and-speed table (one row per agent and speed)
    assert table.count("\n| (") == 2 + 4 and "capture rate" in table and "capture rate" in cap.out
    assert re.search(r"\n\| \(a\) PN \+ ground truth at t \| [0-2]/2 \[[0-9.]+, [0-9.]+\]", table)
    assert (out / "intercept.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_bench_with_untrained_checkpoints(tmp_path):
    from chronofuse.checkpoint import save_checkpoint
    from chronofuse.models import build_model
    from chronofuse.runconfig import TrainConfig

    for variant in ("rvt", "chronofuse"):
        model = build_model(size="nano", variant=variant, num_classes=3)
        ck = save_checkpoint(tmp_path / "ck" / f"{variant}.pt", {
            "model": model.state_dict(),
            "train_config": TrainConfig(variant=variant, size="nano", num_classes=3).to_dict(),
            "model_info": {"size": "nano", "variant": variant, "num_classes": 3}})
    agents = ["rvt", "rvt-ego", "rvt-kalman", "chronofuse-ego"]
    rc = main(["intercept-bench", "--episodes", "1", "--speeds", "1", "--agents", *agents,
               "--ckpt-dir", str(ck.parent), "--resolution", "64x48", "--duration", "0.15",
               "--out", str(tmp_path / "res")])
    assert rc == 0
    res = json.loads((tmp_path / "res" / "results.json").read_text())
    assert [r["agent"] for r in res["rows"]] == agents
    assert res["config"]["checkpoints"]["rvt-ego"].endswith("rvt.pt")
    assert res["config"]["checkpoints"]["chronofuse-ego"].endswith("chronofuse.pt")


def test_bench_stabilised_chronofuse_plumbing(tmp_path):
    """chronofuse-stab: an (untrained) ChronoFuse whose config trained on a future-labels file runs through
    EgoReprojectDetector("cutoff"); one trained on the labels is refused (exit 2)."""
    from chronofuse.checkpoint import save_checkpoint
    from chronofuse.data import DataConfig
    from chronofuse.models import build_model
    from simbench.envs.ego_labels import FUTURE_LABELS

    model = build_model(size="nano", variant="chronofuse", num_classes=3)
    for name, data in (("stab", DataConfig(future_labels=FUTURE_LABELS)), ("plain", DataConfig())):
        save_checkpoint(tmp_path / name / "chronofuse-stab.pt", {
            "model": model.state_dict(), "model_info": {"size": "nano", "variant": "chronofuse", "num_classes": 3},
            "train_config": TrainConfig(variant="chronofuse", size="nano", num_classes=3, data=data).to_dict()})
    args = ["intercept-bench", "--episodes", "1", "--speeds", "1", "--agents", "chronofuse-stab",
            "--resolution", "64x48", "--duration", "0.1"]
    assert main([*args, "--ckpt-dir", str(tmp_path / "stab"), "--out", str(tmp_path / "res")]) == 0
    res = json.loads((tmp_path / "res" / "results.json").read_text())
    assert [r["agent"] for r in res["rows"]] == ["chronofuse-stab"]
    assert res["config"]["checkpoints"]["chronofuse-stab"].endswith("chronofuse-stab.pt")
    with pytest.raises(SystemExit) as e:
        raise SystemExit(main([*args, "--ckpt-dir", str(tmp_path / "plain"), "--out", str(tmp_path / "r2")]))
    assert e.value.code == 2


@pytest.mark.parametrize("argv", [["--episodes", "0"], ["--speeds", "-1"], ["--agents", "nope"],
                                  ["--rvt-ckpt", "/nonexistent.pt", "--agents", "rvt"], ["--resolution", "64"],
                                  ["--horizon-ms", "-1"], ["--duration", "0"], ["--device", "tpu"]])
def test_bench_bad_arguments_exit_2(argv, tmp_path):
    with pytest.raises(SystemExit) as e:
        rc = main(["intercept-bench", *argv, "--out", str(tmp_path)])
        raise SystemExit(rc)
    assert e.value.code == 2


def test_default_out_is_not_the_committed_record():
    from simbench.cli.intercept_bench import DEFAULT_OUT
    assert DEFAULT_OUT.parts[:2] == ("results", "intercept") and DEFAULT_OUT != Path("results/intercept")


def _bench(tmp_path, name, *extra):
    out = tmp_path / name
    rc = main(["intercept-bench", "--episodes", "2", "--speeds", "1", "--agents", "gt-delayed", "gt-delayed-ego",
               "gt-delayed-ego-kalman", "--duration", "0.3", "--resolution", "64x48", "--out", str(out), *extra])
    assert rc == 0
    return out


def test_worker_count_does_not_change_results_and_video(tmp_path):
    a = _bench(tmp_path, "w1", "--workers", "1", "--video")
    b = _bench(tmp_path, "w2", "--workers", "2")
    assert (a / "results.json").read_bytes() == (b / "results.json").read_bytes()
    res = json.loads((a / "results.json").read_text())
    seeds = {k: [e["seed"] for e in v] for k, v in res["episodes"].items()}
    assert len({tuple(s) for s in seeds.values()}) == 1            # the same episode seeds for every agent
    assert {p["agent"] for p in res["paired"]} == {"gt-delayed-ego", "gt-delayed-ego-kalman"}
    assert all(0 <= r["capture_ci95"][0] <= r["capture_ci95"][1] <= 1 for r in res["rows"])
    import cv2
    for agent in ("gt-delayed", "gt-delayed-ego", "gt-delayed-ego-kalman"):
        cap = cv2.VideoCapture(str(a / "video" / f"{agent}.mp4"))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        cap.release()
        assert n == res["episodes"][f"{agent}@1x"][0]["steps"]


def test_an_interrupted_run_resumes_from_its_episode_files(tmp_path, capsys):
    """Episodes land in OUT/.episodes as they finish; a rerun reads them (keeping the files), runs the missing and
    unreadable ones, and writes the results of an uninterrupted run without a cache."""
    fresh = _bench(tmp_path, "fresh", "--no-cache")
    assert not (fresh / ".episodes").exists()
    out = _bench(tmp_path, "res", "--workers", "2")
    files = sorted((out / ".episodes").rglob("*.json"))
    assert len(files) == 6 and {f.parent.name for f in files} == {"gt-delayed@1x", "gt-delayed-ego@1x",
                                                                   "gt-delayed-ego-kalman@1x"}
    assert (out / "results.json").read_bytes() == (fresh / "results.json").read_bytes()
    files[0].unlink()                              # interrupted before this episode finished
    files[1].write_text("{trunc")                  # killed while writing (atomic writes make this unlikely)
    kept = {f: f.stat().st_mtime_ns for f in files[2:]}
    capsys.readouterr()
    _bench(tmp_path, "res")
    err = capsys.readouterr().err
    assert "4 of 6 episodes from" in err and "episodes' own wall time summed" in err
    assert all(f.stat().st_mtime_ns == t for f, t in kept.items()) and files[0].is_file()
    assert json.loads(files[1].read_text())["record"]["seed"] in (0, 1)
    assert (out / "results.json").read_bytes() == (fresh / "results.json").read_bytes()
    capsys.readouterr()                            # another output folder, the same episode files (--cache-dir)
    other = _bench(tmp_path, "other", "--cache-dir", str(out / ".episodes"))
    assert "6 of 6 episodes from" in capsys.readouterr().err and not (other / ".episodes").exists()
    rows = [json.loads((d / "results.json").read_text())["rows"] for d in (other, fresh)]
    assert rows[0] == rows[1]


def test_episode_keys_change_with_what_decides_an_episode(tmp_path):
    import dataclasses

    from simbench.envs.bench import BenchSettings, episode_keys

    s = BenchSettings(width=64, height=48, duration_s=0.3)
    ck = tmp_path / "a.pt"
    ck.write_bytes(b"weights a")
    tasks = [("gt", None, 1.0, 0, s), ("gt", None, 1.0, 1, s), ("gt", None, 2.0, 0, s), ("gt-delayed", None, 1.0, 0, s),
             ("rvt", str(ck), 1.0, 0, s)]
    keys = episode_keys(tasks, s)
    assert len(set(keys)) == len(keys) and episode_keys(tasks, s) == keys
    assert episode_keys(tasks, dataclasses.replace(s, duration_s=0.4))[0] != keys[0]
    ck.write_bytes(b"weights b")                   # other weights at the same path: another episode
    assert episode_keys(tasks, s)[4] != keys[4]
    scene = tmp_path / "scene.yaml"                # an edited scene file under the same name: another episode
    from simbench.resources import scenes_dir
    text = (scenes_dir() / "intercept.yaml").read_text()
    scene.write_text(text)
    s2 = dataclasses.replace(s, scene=str(scene))
    k2 = episode_keys(tasks, s2)
    scene.write_text(text.replace("hfov_deg: 25.0", "hfov_deg: 30.0"))
    assert episode_keys(tasks, s2) != k2


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_bench_workers_exit_when_parent_is_sigkilled(python_process):
    script = (f"{SIGINT_DEFAULT}from simbench.envs.bench import BenchSettings, run_tasks; "
              "s = BenchSettings(width=64, height=48, duration_s=8.0); "
              "run_tasks([('gt-delayed', None, 4.0, i, s) for i in range(40)], 2)")
    proc = python_process(script, stderr=subprocess.DEVNULL)
    kids: set[int] = set()

    def started() -> bool:  # 2 workers + the resource tracker
        kids.clear()
        kids.update(children(proc.pid))
        return len(kids) >= 3
    wait_while_running(proc, started, timeout_s=120)
    assert len(kids) >= 3, kids
    time.sleep(2.0)                              # workers inside their episodes
    kill_and_assert_workers_exit(proc, kids)


def test_bad_checkpoint_and_wrong_resolution_are_one_line_errors(tmp_path, capsys):
    from chronofuse.checkpoint import save_checkpoint
    from chronofuse.models import build_model
    from chronofuse.runconfig import TrainConfig

    bad = tmp_path / "rvt.pt"
    bad.write_bytes(b"not a checkpoint")
    rc = _run_exit(["intercept-bench", "--agents", "rvt", "--rvt-ckpt", str(bad), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "rvt.pt" in err[0]
    data = tmp_path / "data"
    data.mkdir()
    (data / "dataset.json").write_text(json.dumps({"format": "simbench", "config": {"width": 64, "height": 48}}))
    model = build_model(size="nano", variant="rvt", num_classes=3)
    ck = save_checkpoint(tmp_path / "ok" / "rvt.pt", {
        "model": model.state_dict(), "train_config": TrainConfig(variant="rvt", size="nano", num_classes=3,
                                                                 data_dir=str(data)).to_dict(),
        "model_info": {"size": "nano", "variant": "rvt", "num_classes": 3}})
    rc = _run_exit(["intercept-bench", "--agents", "rvt", "--rvt-ckpt", str(ck), "--resolution", "96x64",
                    "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "trained at 64x48" in err[0] and "96x64" in err[0]
    assert not (tmp_path / "o").exists()                     # refused before any work


def _run_exit(argv) -> int:
    with pytest.raises(SystemExit) as e:
        raise SystemExit(main(argv))
    return int(e.value.code)
