"""Does the Cross-Time Fusion Module train within a short fine-tune? Zero-init BN vs a higher fusion lr vs γ = 1.

The fusion branch P_ℓ = SiLU(BN(Conv1×1)) starts with BN γ = β = 0, so F̃ = F + R starts as the identity and the
1×1 convolutions get no gradient until γ moves; AdamW moves γ by at most ≈ lr per step, so at a fine-tuning lr of
5e-4 over a few hundred steps the branch stays nearly closed (the study's first ChronoFuse and FT-only agreed to
0.03 sAP). Candidates, each fine-tuned from the same RVT initialisation on the same render-free toy data
(`chronofuse.data.synthetic`), same steps and batches:

- ``zero-init ×1``: the paper's init, fusion at the fine-tune lr;
- ``zero-init ×10``: the paper's init, fusion parameters at 10 × the fine-tune lr (`TrainConfig.fusion_lr_mult`);
- ``γ = 1 ×1``: BN γ = 1 at init (the branch is open, and has gradient, from step one; F̃ ≠ F at step 0).

Reported: ||R|| / ||F|| (fused contribution relative to the present pyramid, mean over levels, on validation
batches), mean |γ| of the fusion BNs, and the validation loss on future targets next to FT-only (no fusion).

    .venv/bin/python benchmarks/bench_fusion_lr.py [--steps 150] [--pretrain 300]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch

from chronofuse.data import SequenceSet, open_sequences, stream_batches
from chronofuse.data.synthetic import write_toy_dataset
from chronofuse.inference import load_checkpoint
from chronofuse.runconfig import TrainConfig
from chronofuse.train import train


def fused_ratio(model: torch.nn.Module, data_dir: Path, cfg: TrainConfig, batches: int = 4) -> float:
    """Mean over levels and batches of ||F̃ − F|| / ||F|| on the validation split."""
    seqs = SequenceSet(open_sequences(str(data_dir), "simbench", "val", None), cfg.data)
    cfg.data.pad_multiple = model.input_size_multiple
    ratios, state = [], None
    captured: dict[str, list] = {}

    def hook(_m, inputs, output):
        captured["present"] = inputs[1]
        captured["fused"] = output
    h = model.fusion.register_forward_hook(hook)
    try:
        with torch.no_grad():
            for i, batch in enumerate(stream_batches(seqs, 4, cfg.seq_len)):
                if i >= batches:
                    break
                for l in range(batch.seq_len):
                    _, state = model(batch.x[l].float(), state, batch.is_first[l])
                    for f, g in zip(captured["present"], captured["fused"]):
                        ratios.append(float((g - f).norm() / f.norm().clamp(min=1e-12)))
    finally:
        h.remove()
    return sum(ratios) / len(ratios)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=150, help="fine-tuning steps per candidate")
    ap.add_argument("--pretrain", type=int, default=300, help="steps of the shared RVT initialisation")
    ap.add_argument("--lr", type=float, default=5e-4, help="fine-tuning peak lr")
    args = ap.parse_args()
    torch.set_num_threads(1)
    root = Path(tempfile.mkdtemp(prefix="fusion-lr-"))
    data = write_toy_dataset(root / "data", splits={"train": 6, "val": 2}, height=64, width=96,
                             duration_us=1_000_000, label_hz=30.0, speed_px_s=(120.0, 300.0))
    base = dict(data_dir=str(data), batch_size=8, seq_len=4, threads=1, seed=0, val_batches=8, log_every=50,
                num_classes=3)
    t0 = time.perf_counter()
    train(TrainConfig(variant="rvt", steps=args.pretrain, lr=2e-3, val_every=args.pretrain, ckpt_every=args.pretrain,
                      **base), root / "rvt", progress=False)
    init = str(root / "rvt" / "last.pt")
    import chronofuse.models.fusion as fusion_mod
    orig = fusion_mod.LevelProjection.__init__

    def gamma_one(self, channels, **kw):  # the "γ = 1" candidate: standard BN init
        orig(self, channels, **kw)
        torch.nn.init.ones_(self.bn.weight)
    results = []
    for name, variant, mult, patch in (("FT-only (no fusion)", "ft-only", 1.0, False),
                                       ("zero-init ×1", "chronofuse", 1.0, False),
                                       ("zero-init ×10", "chronofuse", 10.0, False),
                                       ("γ = 1 ×1", "chronofuse", 1.0, True)):
        fusion_mod.LevelProjection.__init__ = gamma_one if patch else orig
        try:
            out = root / name.replace(" ", "_").replace("×", "x").replace("(", "").replace(")", "").replace("=", "")
            res = train(TrainConfig(variant=variant, steps=args.steps, lr=args.lr, fusion_lr_mult=mult, init=init,
                                    val_every=args.steps, ckpt_every=args.steps, **base), out, progress=False)
        finally:
            fusion_mod.LevelProjection.__init__ = orig
        model, cfg = load_checkpoint(out / "last.pt")
        if model.fusion is not None:
            ratio = fused_ratio(model, data, cfg)
            gam = torch.cat([p.bn.weight.detach().abs() for p in model.fusion.proj]).mean().item()
        else:
            ratio = gam = float("nan")
        results.append((name, ratio, gam, res.val_loss))
    print(f"toy 64x96, RVT init {args.pretrain} steps, fine-tunes {args.steps} steps at lr {args.lr:g}, batch 8x4, "
          f"1 thread; {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    print("| candidate | ‖R‖ / ‖F‖ | mean abs γ | val loss (future) |")
    print("|---|---:|---:|---:|")
    for name, ratio, gam, vl in results:
        print(f"| {name} | {ratio:.4f} | {gam:.4f} | {vl:.4f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
