"""`simbench demo`: render-free demo of the event pipeline.

Procedural frames (a textured disk and a textured square moving over a smoothed-noise background, linear
luminance, pure numpy) → `EventSimulator` → ``OUT/events.h5`` (through `chronofuse.io.EventsWriter`) → a printed
summary, ``OUT/summary.json`` and ``OUT/event_frame.png`` (the last 20 ms of events, `chronofuse.viz` colours).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from chronofuse.cli.options import ms_arg
from chronofuse.errors import InputError
from chronofuse.fileio import atomic_write_bytes, atomic_write_json
from chronofuse.io import EventsReader, EventsWriter
from chronofuse.viz import event_frame
from simbench.events import EVENT_DTYPE, PRESETS, DVSConfig, EventSimulator
from simbench.events.synthetic import smooth_texture
from simbench.generate.config import parse_resolution

#: events per EventsWriter.append (fewer, larger HDF5 writes)
_FLUSH_EVENTS = 1 << 17
#: length of the event window drawn in the PNG (µs)
_PNG_WINDOW_US = 20_000


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="output folder (created if missing)")
    p.add_argument("--duration", type=float, default=1.0, help="simulated duration in s (default 1.0)")
    p.add_argument("--resolution", default="320x240", help="sensor size WxH in px (default 320x240)")
    p.add_argument("--seed", type=int, default=0, help="seed of the scene texture and the DVS noise (default 0)")
    p.add_argument("--dvs", choices=PRESETS, default="realistic", help="DVS preset (default realistic)")
    p.add_argument("--frame-ms", default="1", help="interval between synthetic frames in ms (default 1)")


class DemoScene:
    """Procedural linear-luminance frames: a textured disk on a Lissajous path and a checkered square moving
    left-right, over a static smoothed-noise background. Edges are anti-aliased over 1 px so sub-pixel motion
    changes luminance smoothly. Deterministic in `seed`.
    """

    def __init__(self, width: int, height: int, seed: int) -> None:
        self.w, self.h = width, height
        self.bg = smooth_texture(height, width, sigma_px=max(2.0, min(width, height) / 40), log_std=0.35,
                                 mean=0.25, seed=seed)
        rng = np.random.default_rng(seed + 1)
        self.phase = rng.uniform(0, 2 * np.pi, 3)
        s = min(width, height)
        self.radius = 0.12 * s
        self.half = 0.08 * s

    def frame(self, t_s: float) -> np.ndarray:
        """The frame at time `t_s` (s), float32 (H, W) in [0, 1]."""
        img = self.bg.copy()
        w, h, ph = self.w, self.h, self.phase
        # textured disk: angular stripes that rotate with the disk
        cx = w / 2 + 0.3 * w * np.sin(2 * np.pi * 0.9 * t_s + ph[0])
        cy = h / 2 + 0.28 * h * np.sin(2 * np.pi * 1.3 * t_s + ph[1])
        self._paste(img, cx, cy, self.radius + 1, lambda dx, dy: (
            np.clip(self.radius - np.hypot(dx, dy) + 0.5, 0.0, 1.0),
            0.55 + 0.35 * np.cos(5 * np.arctan2(dy, dx) + 4 * np.pi * t_s)))
        # checkered square moving left-right
        sx = w / 2 + 0.38 * w * np.sin(2 * np.pi * 0.6 * t_s + ph[2])
        sy = 0.75 * h
        cell = max(self.half / 2, 1.0)
        self._paste(img, sx, sy, self.half + 1, lambda dx, dy: (
            np.clip(self.half - np.abs(dx) + 0.5, 0.0, 1.0) * np.clip(self.half - np.abs(dy) + 0.5, 0.0, 1.0),
            np.where((np.floor(dx / cell) + np.floor(dy / cell)) % 2 == 0, 0.9, 0.08)))
        return img

    def _paste(self, img: np.ndarray, cx: float, cy: float, r: float, shape) -> None:
        x0, x1 = max(int(cx - r) - 1, 0), min(int(cx + r) + 2, self.w)
        y0, y1 = max(int(cy - r) - 1, 0), min(int(cy + r) + 2, self.h)
        if x0 >= x1 or y0 >= y1:
            return
        dx = np.arange(x0, x1, dtype=np.float64)[None, :] + 0.5 - cx
        dy = np.arange(y0, y1, dtype=np.float64)[:, None] + 0.5 - cy
        alpha, value = shape(dx, dy)
        patch = img[y0:y1, x0:x1]
        img[y0:y1, x0:x1] = (patch * (1 - alpha) + value * alpha).astype(np.float32)


def event_frame_png(events: np.ndarray, width: int, height: int) -> bytes:
    """PNG bytes of the `chronofuse.viz` event frame of `events` (a pixel shows its latest event)."""
    ok, buf = cv2.imencode(".png", event_frame(events, height, width))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


@dataclass(frozen=True)
class _Plan:
    """What `simbench demo` runs: sensor size (px), frame interval (µs) and number of frames."""

    width: int
    height: int
    frame_us: int
    n_frames: int

    @property
    def end_us(self) -> int:
        """Time of the last frame (µs)."""
        return (self.n_frames - 1) * self.frame_us

    @property
    def png_from_us(self) -> int:
        """Start of the PNG window (µs, exclusive)."""
        return self.end_us - _PNG_WINDOW_US


@dataclass
class _Stream:
    """Counts and timings of one simulated stream, and the events of the PNG window."""

    n_total: int = 0
    n_on: int = 0
    t_gen: float = 0.0
    t_sim: float = 0.0
    t_write: float = 0.0
    tail: list[np.ndarray] = field(default_factory=list)

    @property
    def n_off(self) -> int:
        return self.n_total - self.n_on

    def tail_events(self) -> np.ndarray:
        return np.concatenate(self.tail) if self.tail else np.empty(0, dtype=EVENT_DTYPE)


def _plan(args: argparse.Namespace) -> _Plan:
    """The checked arguments (InputError naming the flag otherwise)."""
    width, height = parse_resolution(args.resolution)
    if not (args.duration > 0 and np.isfinite(args.duration)):
        raise InputError(f"--duration must be > 0 s, got {args.duration}")
    frame_us = ms_arg(args.frame_ms, "--frame-ms", minimum=0.001)
    n_frames = int(round(args.duration * 1e6)) // frame_us + 1
    if n_frames < 2:
        raise InputError(f"--duration {args.duration} is shorter than one frame interval ({args.frame_ms} ms)")
    return _Plan(width, height, frame_us, n_frames)


def _simulate(plan: _Plan, scene: DemoScene, sim: EventSimulator, writer: EventsWriter) -> _Stream:
    """Feed every frame to the simulator and append its events to `writer` in batches of ≥ `_FLUSH_EVENTS`."""
    st = _Stream()
    pending: list[np.ndarray] = []
    n_pending = 0
    for k in range(plan.n_frames):
        t_us = k * plan.frame_us
        a = time.perf_counter()
        frame = scene.frame(t_us * 1e-6)
        b = time.perf_counter()
        ev = sim.feed(frame, t_us)
        st.t_gen += b - a
        st.t_sim += time.perf_counter() - b
        if ev.size:
            st.n_total += ev.size
            st.n_on += int(np.count_nonzero(ev["p"]))
            pending.append(ev)
            n_pending += ev.size
            if t_us > plan.png_from_us:
                st.tail.append(ev[ev["t"] > plan.png_from_us])
        if n_pending >= _FLUSH_EVENTS or (k == plan.n_frames - 1 and pending):
            d = time.perf_counter()
            writer.append(np.concatenate(pending))
            pending, n_pending = [], 0
            st.t_write += time.perf_counter() - d
    d = time.perf_counter()
    writer.close(duration_us=plan.end_us + 1)
    st.t_write += time.perf_counter() - d
    return st


def _summary(args: argparse.Namespace, plan: _Plan, cfg: DVSConfig, st: _Stream) -> dict:
    """The ``summary.json`` record."""
    sim_s = plan.end_us * 1e-6
    return {
        "command": "simbench demo",
        "resolution": [plan.width, plan.height],
        "seed": args.seed,
        "dvs_preset": args.dvs,
        "dvs": cfg.to_dict(),
        "frame_interval_us": plan.frame_us,
        "frames": plan.n_frames,
        "duration_us": plan.end_us,
        "events": st.n_total,
        "events_on": st.n_on,
        "events_off": st.n_off,
        "on_off_ratio": (st.n_on / st.n_off) if st.n_off else None,
        "event_rate_mev_per_s": st.n_total / sim_s / 1e6,
        "timings_s": {"frames": round(st.t_gen, 4), "simulate": round(st.t_sim, 4), "write": round(st.t_write, 4)},
        "simulator_frames_per_s": (plan.n_frames / st.t_sim) if st.t_sim > 0 else None,
        "files": {"events": "events.h5", "event_frame": "event_frame.png"},
        "png_window_us": [max(plan.png_from_us, 0), plan.end_us],
    }


def _print_report(args: argparse.Namespace, plan: _Plan, st: _Stream, out: Path) -> None:
    sim_s = plan.end_us * 1e-6
    ratio = f"{st.n_on / st.n_off:.2f}" if st.n_off else "inf"
    print(f"simbench demo: {plan.width}x{plan.height}, {plan.n_frames} frames every {plan.frame_us} µs "
          f"({sim_s:.3f} s), DVS preset {args.dvs}, seed {args.seed}")
    print(f"  events: {st.n_total} ({st.n_on} ON / {st.n_off} OFF, ON/OFF ratio {ratio}), "
          f"rate {st.n_total / sim_s / 1e6:.3f} Mev/s of sensor time")
    print(f"  timings: frames {st.t_gen:.2f} s, simulator {st.t_sim:.2f} s "
          f"({plan.n_frames / max(st.t_sim, 1e-9):.0f} frames/s), writing {st.t_write:.2f} s")
    print(f"  wrote {out / 'events.h5'}, {out / 'event_frame.png'}, {out / 'summary.json'}")


def run(args: argparse.Namespace) -> int:
    plan = _plan(args)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    cfg = DVSConfig.preset(args.dvs)
    events_path = out / "events.h5"
    with EventsWriter(events_path, plan.height, plan.width) as writer:
        st = _simulate(plan, DemoScene(plan.width, plan.height, args.seed),
                       EventSimulator(plan.height, plan.width, cfg, seed=args.seed), writer)
    with EventsReader(events_path) as r:        # read back: the file is complete and consistent
        if r.num_events != st.n_total:
            raise RuntimeError(f"events.h5 holds {r.num_events} events, expected {st.n_total}")
    atomic_write_bytes(out / "event_frame.png", event_frame_png(st.tail_events(), plan.width, plan.height))
    atomic_write_json(out / "summary.json", _summary(args, plan, cfg, st))
    _print_report(args, plan, st, out)
    return 0
