"""`chronofuse eval` with --predictions on a tiny simbench-format dataset; bad input exits 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from chronofuse.cli import main
from chronofuse.eval.runner import label_grid, save_predictions
from chronofuse.io import BBOX_DTYPE, make_events, save_labels, write_events

HZ = 50.0
DUR = 400_000
D_MS = "40"


def _write_seq(folder, seed):
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True)
    n = 200
    t = np.sort(rng.integers(0, DUR, n))
    write_events(folder / "events.h5", make_events(t, rng.integers(0, 64, n), rng.integers(0, 48, n),
                                                   rng.integers(0, 2, n)), 48, 64, duration_us=DUR)
    grid = label_grid({"label_hz": HZ}, DUR)
    rows = []
    for tt in grid.tolist():
        if tt >= 300_000:          # last frames empty: false positives there must count
            continue
        rows.append((tt, 5 + 40 * tt / 1e6, 8, 12, 10, 0, 1, 1.0))
        rows.append((tt, 30, 20 - 20 * tt / 1e6, 8, 8, 1, 2, 1.0))
    save_labels(folder / "labels.npy", np.array(rows, dtype=BBOX_DTYPE))
    (folder / "meta.json").write_text(json.dumps({"label_hz": HZ, "duration_us": DUR,
                                                  "class_names": ["drone", "bird", "insect"]}))
    return np.load(folder / "labels.npy")


@pytest.fixture()
def dataset(tmp_path):
    root = tmp_path / "data"
    labs = {f"test/seq_{i}": _write_seq(root / "test" / f"seq_{i}", i) for i in range(2)}
    return root, labs


def test_eval_cli_predictions(dataset, tmp_path, capsys):
    root, labs = dataset
    preds = {}
    for k, lab in labs.items():
        o = lab[lab["t"] >= 40000].copy()      # oracle at Δ = 40 ms
        o["t"] -= 40000
        preds[k.split("/")[-1]] = o           # keyed by sequence name (unique)
    pfile = tmp_path / "p.npz"
    grid = np.arange(0, DUR, 20000, dtype=np.int64)   # all steps: also those whose target is an empty frame
    save_predictions(pfile, preds, step_times={k: grid for k in preds})
    out = tmp_path / "res" / "x.json"
    rc = main(["eval", "--data", str(root), "--predictions", str(pfile), "--horizon-ms", D_MS,
               "--skip-first-ms", D_MS, "--out", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    assert res["sAP"] == pytest.approx(100.0) and set(res["per_class"]) == {"drone", "bird", "insect"}
    assert res["n_images"] == 2 * (20 - 2)    # full 50 Hz grid minus the skipped first 40 ms
    assert "| sAP |" in capsys.readouterr().out.replace(" sAP | sAP50", " sAP |")
    # constant-velocity baseline on the stale detector (Δ=0 outputs) recovers most of the gap
    stale_file = tmp_path / "stale.npz"
    save_predictions(stale_file, {k: v for k, v in labs.items()})
    for base in ("none", "cv", "kalman"):
        rc = main(["eval", "--data", str(root), "--predictions", str(stale_file), "--horizon-ms", D_MS,
                   "--skip-first-ms", "80", "--baseline", base, "--out", str(tmp_path / f"{base}.json")])
        assert rc == 0
    (tmp_path / "kf.json").write_text(json.dumps({"meas_std": 0.03, "accel_std": 10.0}))
    assert main(["eval", "--data", str(root), "--predictions", str(stale_file), "--horizon-ms", D_MS,
                 "--baseline", "kalman", "--kalman-config", str(tmp_path / "kf.json"),
                 "--out", str(tmp_path / "kf_res.json")]) == 0
    (tmp_path / "kf_bad.json").write_text(json.dumps({"nope": 1}))
    assert main(["eval", "--data", str(root), "--predictions", str(stale_file), "--baseline", "kalman",
                 "--kalman-config", str(tmp_path / "kf_bad.json"), "--out", str(tmp_path / "kf_res.json")]) == 2
    sap = {b: json.loads((tmp_path / f"{b}.json").read_text())["sAP"] for b in ("none", "cv", "kalman")}
    assert sap["cv"] > sap["none"] + 10 and sap["kalman"] > sap["none"] + 10
    # streaming with a drawn runtime distribution, deterministic
    for i in range(2):
        rc = main(["eval", "--data", str(root), "--predictions", str(stale_file), "--protocol", "streaming",
                   "--runtime", "normal:30,5", "--seed", "3", "--out", str(tmp_path / f"s{i}.json")])
        assert rc == 0
    a, b = (json.loads((tmp_path / f"s{i}.json").read_text()) for i in range(2))
    assert a["sAP"] == b["sAP"] and 0 < a["mean_staleness_ms"] < 100 and a["n_missed_images"] >= 1


def test_eval_cli_bad_input(dataset, tmp_path, capsys):
    root, labs = dataset
    out = str(tmp_path / "x.json")
    bad = tmp_path / "bad.npz"
    np.savez(bad, **{"seq_0": np.zeros(3)})
    unknown = tmp_path / "unknown.npz"
    save_predictions(unknown, {"nope": labs["test/seq_0"]})
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"not a zip")
    cases = [
        ["--predictions", str(bad)],
        ["--predictions", str(unknown)],
        ["--predictions", str(corrupt)],
        ["--predictions", str(tmp_path / "missing.npz")],
        [],                                                               # neither --ckpt nor --predictions
        ["--predictions", str(bad), "--protocol", "streaming"],           # no --runtime
        ["--predictions", str(unknown), "--horizon-ms", "abc"],
    ]
    for extra in cases:
        rc = main(["eval", "--data", str(root), "--out", out, *extra])
        err = capsys.readouterr().err
        assert rc == 2, extra
        assert "error" in err and "Traceback" not in err
    rc = main(["eval", "--data", str(tmp_path / "nodata"), "--predictions", str(bad), "--out", out])
    assert rc == 2


def _tiny_checkpoint(path):
    import torch

    from chronofuse.checkpoint import save_checkpoint
    from chronofuse.data.config import DataConfig
    from chronofuse.models import build_model
    from chronofuse.runconfig import TrainConfig

    torch.manual_seed(0)
    cfg = TrainConfig(size="nano", variant="chronofuse", num_classes=3,
                      data=DataConfig(window_us=40000, stride_us=40000, horizon_us=40000))
    model = build_model("nano", "chronofuse", 3)
    save_checkpoint(path, {"step": 0, "train_config": cfg.to_dict(), "model": model.state_dict(),
                           "model_info": {"size": "nano", "variant": "chronofuse", "num_classes": 3}})


def test_eval_and_latency_with_checkpoint(dataset, tmp_path, capsys):
    """--ckpt runs the (untrained) model causally; measured runtimes feed the streaming protocol; latency CLI."""
    root, _ = dataset
    ckpt = tmp_path / "m.pt"
    _tiny_checkpoint(ckpt)
    saved = tmp_path / "pred.npz"
    rc = main(["eval", "--data", str(root), "--ckpt", str(ckpt), "--horizon-ms", D_MS, "--protocol", "streaming",
               "--runtime", "measured", "--save-predictions", str(saved), "--out", str(tmp_path / "r.json")])
    assert rc == 0
    res = json.loads((tmp_path / "r.json").read_text())
    assert res["model"]["variant"] == "chronofuse" and res["n_steps"] == 2 * 9   # steps 40, 80, ..., 360 ms
    z = np.load(saved)
    assert z["runtime_us/test/seq_0"].size == z["step_times/test/seq_0"].size == 9
    rc = main(["latency", "--ckpt", str(ckpt), "--data", str(root), "--steps", "12", "--warmup", "2",
               "--threads", "1", "--out", str(tmp_path / "lat.json")])
    assert rc == 0
    lat = json.loads((tmp_path / "lat.json").read_text())
    assert lat["n_steps"] >= 12
    parts = sum(lat[p]["mean"] for p in ("representation", "inference", "decoding_nms"))
    assert lat["end_to_end"]["mean"] == pytest.approx(parts)
    assert "end_to_end" in capsys.readouterr().out
    assert main(["latency", "--ckpt", str(tmp_path / "nope.pt"), "--data", str(root)]) == 2
    assert main(["eval", "--data", str(root), "--ckpt", str(tmp_path / "nope.pt"), "--out", "x.json"]) == 2


def test_inference_loads_checkpoints_without_the_training_package():
    """Layering: the checkpoint format and run config are neutral modules; inference never imports chronofuse.train."""
    import subprocess
    import sys
    code = ("import sys; from chronofuse.inference import load_checkpoint; from chronofuse.eval import runner; "
            "print(sorted(m for m in sys.modules if m.startswith('chronofuse.train')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    assert out.stdout.strip() == "[]"
