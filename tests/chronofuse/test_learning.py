"""The detector learns: on a render-free toy problem (`chronofuse.data.synthetic`: bright squares moving over a dark
background, exact boxes), the nano RVT detector trained for a few hundred CPU steps must reach a fixed AP on its own
training sequences. It fails if a change stops the pipeline from learning — wrong box scaling or padding, a broken
loss or assignment, a dead head, targets shifted in time, empty frames mislabelled — which the mechanical training
tests cannot see. The thresholds sit well below what the recipe reaches (see the assertion messages) and far above
the untrained model (≈ 0)."""

from __future__ import annotations

import pytest
import torch

from chronofuse.data.synthetic import write_toy_dataset
from chronofuse.datasets import find_sequences, load_sequence
from chronofuse.eval import evaluate_streaming
from chronofuse.inference import load_checkpoint, predict_sequence
from chronofuse.runconfig import TrainConfig
from chronofuse.train import read_log, train

#: training-set AP (percent) the toy recipe must reach
MIN_AP50 = 60.0
MIN_AP = 25.0


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    root = tmp_path_factory.mktemp("learn")
    data = write_toy_dataset(root / "data", splits={"train": 2}, height=64, width=64, duration_us=1_000_000,
                             label_hz=30.0, n_objects=2, seed=3, speed_px_s=(20.0, 60.0))
    torch.set_num_threads(1)
    cfg = TrainConfig(data_dir=str(data), split="train", val_split=None, variant="rvt", size="nano", num_classes=3,
                      steps=240, batch_size=8, seq_len=2, lr=2e-3, threads=1, seed=0, log_every=20, ckpt_every=240,
                      augment=False)
    train(cfg, root / "run", progress=False)
    return data, root / "run"


def _ap(model, cfg, data) -> dict:
    preds, labels, times, steps = {}, {}, {}, {}
    from chronofuse.data.windows import step_times
    for p in find_sequences(data / "speed_1x" / "train"):
        seq = load_sequence(p, format="simbench")
        preds[seq.name] = predict_sequence(model, seq, cfg.data, conf_threshold=0.01)
        labels[seq.name], times[seq.name] = seq.labels, seq.label_times
        steps[seq.name] = step_times(seq.duration_us, cfg.data)
        seq.close()
    return evaluate_streaming(preds, labels, horizon_us=0, label_times=times, step_times=steps,
                              class_names=("drone", "bird", "insect"))


def test_nano_detector_learns_the_toy_problem(toy):
    data, run = toy
    rows = read_log(run / "log.csv")
    first, last = float(rows[0]["train_loss"]), float(rows[-1]["train_loss"])
    assert last < 0.6 * first, f"training loss {first:.2f} -> {last:.2f}: not learning"
    model, cfg = load_checkpoint(run / "last.pt")
    res = _ap(model, cfg, data)
    print(f"toy training-set AP {res['sAP']:.1f}, AP50 {res['sAP50']:.1f}, loss {first:.2f} -> {last:.2f}")
    assert res["sAP50"] >= MIN_AP50 and res["sAP"] >= MIN_AP, \
        f"training-set AP50 {res['sAP50']:.1f} (need {MIN_AP50}), AP {res['sAP']:.1f} (need {MIN_AP})"


def test_untrained_detector_scores_near_zero(toy):
    """The bar the learning test sets is far above chance: the same model before training."""
    data, run = toy
    from chronofuse.models import build_model
    _, cfg = load_checkpoint(run / "last.pt")
    torch.manual_seed(0)
    res = _ap(build_model(size="nano", variant="rvt", num_classes=3).eval(), cfg, data)
    assert res["sAP50"] < 5.0
