"""The training loop: mixed batches → L recurrent steps → one YOLOX loss over all steps → AdamW/OneCycle step.

Each iteration runs the model over the batch's L steps (carrying the recurrent state and fusion cache from the
previous iteration for stream rows; random-clip rows reset at their first step through ``is_first``), concatenates
the L·B outputs and computes one YOLOX/SimOTA loss on the training targets (future targets Y(t_k+Δ), or
observation targets Y(t_k) for the `rvt` variant), as RVT batches all labelled steps into one head loss. Steps
without a valid target contribute no loss. The state is detached after the step (truncated BPTT over L).
Validation streams every validation sequence once and reports the loss on *future* targets for every variant
(``val_loss``), plus on observation targets (``val_loss_obs``).
"""

from __future__ import annotations

import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from chronofuse.data import MixedBatcher, SequenceSet, open_sequences
from chronofuse.errors import InputError
from chronofuse.fileio import atomic_write_json
from chronofuse.train.checkpoint import load_matching_weights, rng_state, set_rng_state
from chronofuse.checkpoint import read_checkpoint, save_checkpoint
from chronofuse.runconfig import TrainConfig, scaled_lr
from chronofuse.train.csvlog import CSVLog
from chronofuse.train.distributed import (DistInfo, all_sum, any_flag, barrier, gather_objects, init_distributed,
                                          shutdown_distributed)
from chronofuse.train.optim import build_optimizer, build_scheduler
from chronofuse.train.steps import batch_loss, run_steps
from chronofuse.train.validation import validate, validation_sap


@dataclass
class TrainResult:
    """What `train` did: final step, whether it was interrupted, last train/val losses, output folder."""

    step: int
    interrupted: bool
    is_main: bool
    train_loss: float | None
    val_loss: float | None
    out: Path


def resolve_device(name: str) -> torch.device:
    if name == "cuda" or (name == "auto" and torch.cuda.is_available()):
        if not torch.cuda.is_available():
            raise InputError("train: --device cuda but CUDA is not available")
        return torch.device("cuda")
    return torch.device("cpu")


class _StopFlag:
    """SIGINT/SIGTERM → finish the current step, checkpoint, exit; a second SIGINT interrupts immediately."""

    def __init__(self) -> None:
        self.set = False
        self._old: dict[int, Any] = {}

    def _handler(self, signum, frame) -> None:
        if self.set and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.set = True

    def __enter__(self) -> "_StopFlag":
        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[s] = signal.signal(s, self._handler)
            except ValueError:  # not the main thread
                pass
        return self

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def _build_model(cfg: TrainConfig, num_classes: int):
    from chronofuse.models import build_model
    try:
        return build_model(size=cfg.size, variant=cfg.variant, num_classes=num_classes, **cfg.model_overrides())
    except ValueError as exc:
        raise InputError(str(exc)) from None


def _val_sap_columns(net: torch.nn.Module, model: torch.nn.Module, val_set: SequenceSet, cfg: TrainConfig,
                     device: torch.device, info: DistInfo) -> dict[str, float | None]:
    """The ``val_sAP*`` log columns (`chronofuse.train.validation.validation_sap`): at the training target's
    horizon unless `cfg.val_sap_horizon_us` says otherwise, plus ``val_sAP_nopast`` for fusion variants."""
    horizon = cfg.val_sap_horizon_us
    if horizon is None:
        horizon = int(cfg.data.horizon_us) if model.future_targets else 0
    res = validation_sap(net, val_set, horizon, device, info)
    cols = {"val_sAP": res["sAP"], "val_sAP50": res["sAP50"], "val_sAP75": res["sAP75"]}
    if model.uses_fusion:
        cols["val_sAP_nopast"] = validation_sap(net, val_set, horizon, device, info, no_past=True)["sAP"]
    return cols


def _train_only_fusion(model: torch.nn.Module, only: bool) -> None:
    """Freeze (`only`) or unfreeze every parameter outside the fusion module (the fusion warm-up)."""
    fusion = {id(p) for p in model.fusion.parameters()}
    for p in model.parameters():
        if id(p) not in fusion:
            p.requires_grad_(not only)


def _improves(select: str, val_loss: float | None, val_sap: float | None, best: float | None) -> bool:
    """Whether this validation beats `best` on the `select` metric (lower val_loss, higher val_sAP)."""
    if select == "val_loss":
        return val_loss is not None and (best is None or val_loss < best)
    return val_sap is not None and (best is None or val_sap > best)


def train(cfg: TrainConfig, out: str | Path, resume: bool = False, stop_at: int | None = None,
          progress: bool = True) -> TrainResult:
    """Train (or resume) a run in folder `out`; see the module docstring. `stop_at`: stop (with a checkpoint)
    once this global step is reached, e.g. for preemptible jobs. Runs under torchrun with DDP."""
    out = Path(out)
    last = out / "last.pt"
    ckpt = None
    if resume:
        ckpt = read_checkpoint(last)
        cfg = TrainConfig.from_dict(ckpt["train_config"])
    elif last.exists():
        raise InputError(f"{out}: already holds a run (last.pt); pass --resume or choose another --out")
    cfg.validate()
    device = resolve_device(cfg.device)
    info = init_distributed(device.type)
    try:
        return _train(cfg, out, ckpt, stop_at, progress, device, info)
    finally:
        shutdown_distributed()


def _train(cfg: TrainConfig, out: Path, ckpt: dict | None, stop_at: int | None, progress: bool,
           device: torch.device, info: DistInfo) -> TrainResult:
    if device.type == "cuda":
        device = torch.device("cuda", info.local_rank)
    if cfg.threads is not None:
        torch.set_num_threads(cfg.threads)
    if ckpt is not None and ckpt["world_size"] != info.world_size:
        raise InputError(f"checkpoint was written by {ckpt['world_size']} processes, this run has "
                         f"{info.world_size}: resume with the same --nproc_per_node")
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    import random
    random.seed(cfg.seed)

    train_set = SequenceSet(open_sequences(cfg.data_dir, cfg.format, cfg.split, cfg.speeds), cfg.data)
    if cfg.num_classes is None:
        cfg.num_classes = train_set.num_classes()
    num_classes = int(cfg.num_classes)
    model = _build_model(cfg, num_classes).to(device)
    cfg.data.pad_multiple = int(model.input_size_multiple)  # the sets share cfg.data: batches padded once
    val_set = None
    if cfg.val_split:
        try:
            val_set = SequenceSet(open_sequences(cfg.data_dir, cfg.format, cfg.val_split, cfg.speeds), cfg.data)
        except InputError as exc:
            if info.is_main:
                print(f"train: no validation ({exc})", file=sys.stderr)
    future = bool(model.future_targets)
    batcher = MixedBatcher(train_set, cfg.batch_size, cfg.seq_len, future=future, seed=cfg.seed, rank=info.rank,
                           augment=cfg.augment, stream_fraction=cfg.stream_fraction)
    lr = cfg.lr if cfg.lr is not None else scaled_lr(cfg.batch_size * info.world_size)

    if cfg.init and ckpt is None:
        from chronofuse.train.checkpoint import read_init_weights  # ours or RVT's own checkpoints
        init_weights, init_kind = read_init_weights(cfg.init, model.config.dim_head)
        n_ok, n_skip, n_missing = load_matching_weights(model, init_weights)
        if info.is_main:
            print(f"train: --init {cfg.init} ({init_kind}): loaded {n_ok} tensors, skipped {n_skip}, "
                  f"{n_missing} kept fresh", file=sys.stderr)
    optimizer = build_optimizer(model, cfg, lr)
    scheduler = build_scheduler(optimizer, cfg, lr)
    step, best_val, state = 0, None, None
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        scheduler.load_state_dict(ckpt["scheduler"])
        step, best_val = int(ckpt["step"]), ckpt.get("best_val")
        mine = ckpt["ranks"][info.rank]
        batcher.load_state_dict(mine["sampler"])
        set_rng_state(mine["rng"])
        state = None if mine["stream_state"] is None else mine["stream_state"].to(device)

    if info.enabled:
        ddp_kw = {"device_ids": [device.index]} if device.type == "cuda" else {}
        net: torch.nn.Module = torch.nn.parallel.DistributedDataParallel(model, **ddp_kw)
    else:
        net = model
    if info.is_main:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(out / "config.json", {**cfg.to_dict(), "lr_effective": lr, "world_size": info.world_size})
    barrier(info)
    log = CSVLog(out / "log.csv", enabled=info.is_main)

    def checkpoint(path: Path) -> None:
        per_rank = gather_objects({"rng": rng_state(), "sampler": batcher.state_dict(),
                                   "stream_state": None if state is None else state.to("cpu")}, info)
        if info.is_main:
            save_checkpoint(path, {"step": step, "train_config": cfg.to_dict(), "model": model.state_dict(),
                                   "model_info": {"size": cfg.size, "variant": cfg.variant,
                                                  "num_classes": num_classes, "config": model.config.to_dict()},
                                   "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
                                   "world_size": info.world_size, "ranks": per_rank, "best_val": best_val,
                                   "versions": {"torch": torch.__version__}})
        barrier(info)

    samples_per_step = cfg.batch_size * cfg.seq_len * info.world_size
    bar = tqdm(total=cfg.steps, initial=step, disable=not (progress and info.is_main), dynamic_ncols=True,
               unit="step", file=sys.stderr)
    acc = {"loss": 0.0, "iou": 0.0, "obj": 0.0, "cls": 0.0, "n": 0, "time": 0.0}
    last_train, last_val, interrupted = None, None, False
    t_start = time.perf_counter()
    net.train()
    with _StopFlag() as stop:
        while step < cfg.steps:
            t0 = time.perf_counter()
            if model.uses_fusion and cfg.fusion_warmup_steps:
                _train_only_fusion(model, step < cfg.fusion_warmup_steps)
            batch = batcher.next_batch()
            outputs, new_state = run_steps(net, batch, state, device)
            loss, parts, _ = batch_loss(model, outputs, batch, future, device)
            if not torch.isfinite(loss):
                raise FloatingPointError(f"train: non-finite loss {float(loss)} at step {step + 1}")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.clip_grad > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.clip_grad)
            optimizer.step()
            if step + 1 < cfg.steps:  # the schedule has `steps` values; none is needed after the last step
                scheduler.step()
            state = new_state.detach()
            step += 1
            dt = time.perf_counter() - t0
            acc["loss"] += float(loss.detach())
            for k in ("iou", "obj", "cls"):
                acc[k] += float(parts.get(k, 0.0))
            acc["n"] += 1
            acc["time"] += dt
            bar.update(1)
            bar.set_postfix(loss=f"{acc['loss'] / acc['n']:.3f}", sps=f"{samples_per_step / max(dt, 1e-9):.1f}")
            do_val = val_set is not None and ((cfg.val_every and step % cfg.val_every == 0) or step == cfg.steps)
            do_sap = val_set is not None and bool(cfg.val_sap_every) and (step % cfg.val_sap_every == 0
                                                                         or step == cfg.steps)
            do_log = (cfg.log_every and step % cfg.log_every == 0) or do_val or do_sap or step == cfg.steps
            val_loss = val_obs = None
            sap: dict[str, float | None] = {}
            if do_val:
                val_loss, val_obs = validate(net, val_set, cfg, device, info)
                last_val = val_loss
            if do_sap:
                sap = _val_sap_columns(net, model, val_set, cfg, device, info)
            if do_log and acc["n"]:
                # means over the interval and over all processes (every rank logs at the same steps)
                tot = all_sum([acc["loss"], acc["iou"], acc["obj"], acc["cls"], acc["time"]], device, info)
                n = acc["n"] * info.world_size
                last_train = tot[0] / n
                log.write(step=step, lr=float(scheduler.get_last_lr()[0]), train_loss=last_train,
                          train_iou=tot[1] / n, train_obj=tot[2] / n, train_cls=tot[3] / n,
                          samples_per_s=samples_per_step * n / max(tot[4], 1e-9), val_loss=val_loss,
                          val_loss_obs=val_obs, elapsed_s=round(time.perf_counter() - t_start, 3), **sap)
                acc = {"loss": 0.0, "iou": 0.0, "obj": 0.0, "cls": 0.0, "n": 0, "time": 0.0}
            elif do_val or do_sap:
                log.write(step=step, val_loss=val_loss, val_loss_obs=val_obs, **sap)
            if _improves(cfg.select, val_loss, sap.get("val_sAP"), best_val):
                best_val = val_loss if cfg.select == "val_loss" else sap["val_sAP"]
                checkpoint(out / "best.pt")
            stopping = any_flag(stop.set, device, info) or (stop_at is not None and step >= stop_at)
            if stopping or step == cfg.steps or (cfg.ckpt_every and step % cfg.ckpt_every == 0):
                checkpoint(out / "last.pt")
            if stopping:
                interrupted = stop.set
                break
    bar.close()
    return TrainResult(step=step, interrupted=interrupted, is_main=info.is_main, train_loss=last_train,
                       val_loss=last_val, out=out)
