"""`simbench demo`: render-free demo of the event pipeline.

Procedural frames (a textured disk and a textured square moving over a smoothed-noise background, linear
luminance, pure numpy) → `EventSimulator` → ``OUT/events.h5`` (through `chronofuse.io.EventsWriter`) → a printed
summary, ``OUT/summary.json`` and ``OUT/event_frame.png`` (the last 20 ms of events: ON blue, OFF red, on white).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from chronofuse.cli.options import add_renamed, ms_arg
from chronofuse.errors import InputError
from chronofuse.io import EventsReader, EventsWriter
from chronofuse.fileio import atomic_write_bytes, atomic_write_json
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
    add_renamed(p, "--seconds", "--duration S")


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
    """PNG bytes of an event frame: white background, ON events blue, OFF events red (last event wins)."""
    img = np.full((height, width, 3), 255, np.uint8)
    order = np.argsort(events["t"], kind="stable")   # drawn in time order: a pixel's latest event wins
    on = events["p"][order] == 1
    colours = np.where(on[:, None], np.array([255, 80, 0], np.uint8), np.array([0, 0, 220], np.uint8))  # BGR
    img[events["y"][order], events["x"][order]] = colours
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def run(args: argparse.Namespace) -> int:
    width, height = parse_resolution(args.resolution)
    if not (args.duration > 0 and np.isfinite(args.duration)):
        raise InputError(f"--duration must be > 0 s, got {args.duration}")
    frame_us = ms_arg(args.frame_ms, "--frame-ms", minimum=0.001)
    duration_us = int(round(args.duration * 1e6))
    n_frames = duration_us // frame_us + 1
    if n_frames < 2:
        raise InputError(f"--duration {args.duration} is shorter than one frame interval ({args.frame_ms} ms)")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)

    cfg = DVSConfig.preset(args.dvs)
    scene = DemoScene(width, height, args.seed)
    sim = EventSimulator(height, width, cfg, seed=args.seed)
    t_gen = t_sim = t_write = 0.0
    n_on = n_total = 0
    pending: list[np.ndarray] = []
    n_pending = 0
    tail: list[np.ndarray] = []          # events of the PNG window
    t_png0 = (n_frames - 1) * frame_us - _PNG_WINDOW_US
    events_path = out / "events.h5"
    with EventsWriter(events_path, height, width) as writer:
        for k in range(n_frames):
            t_us = k * frame_us
            a = time.perf_counter()
            frame = scene.frame(t_us * 1e-6)
            b = time.perf_counter()
            ev = sim.feed(frame, t_us)
            c = time.perf_counter()
            t_gen += b - a
            t_sim += c - b
            if ev.size:
                n_total += ev.size
                n_on += int(np.count_nonzero(ev["p"]))
                pending.append(ev)
                n_pending += ev.size
                if t_us > t_png0:
                    tail.append(ev[ev["t"] > t_png0])
            if n_pending >= _FLUSH_EVENTS or (k == n_frames - 1 and pending):
                d = time.perf_counter()
                writer.append(np.concatenate(pending))
                pending, n_pending = [], 0
                t_write += time.perf_counter() - d
        d = time.perf_counter()
        writer.close(duration_us=(n_frames - 1) * frame_us + 1)
        t_write += time.perf_counter() - d

    with EventsReader(events_path) as r:        # read back: the file is complete and consistent
        if r.num_events != n_total:
            raise RuntimeError(f"events.h5 holds {r.num_events} events, expected {n_total}")
    tail_ev = np.concatenate(tail) if tail else np.empty(0, dtype=EVENT_DTYPE)
    atomic_write_bytes(out / "event_frame.png", event_frame_png(tail_ev, width, height))

    sim_s = (n_frames - 1) * frame_us * 1e-6
    n_off = n_total - n_on
    summary = {
        "command": "simbench demo",
        "resolution": [width, height],
        "seed": args.seed,
        "dvs_preset": args.dvs,
        "dvs": cfg.to_dict(),
        "frame_interval_us": frame_us,
        "frames": n_frames,
        "duration_us": (n_frames - 1) * frame_us,
        "events": n_total,
        "events_on": n_on,
        "events_off": n_off,
        "on_off_ratio": (n_on / n_off) if n_off else None,
        "event_rate_mev_per_s": n_total / sim_s / 1e6,
        "timings_s": {"frames": round(t_gen, 4), "simulate": round(t_sim, 4), "write": round(t_write, 4)},
        "simulator_frames_per_s": (n_frames / t_sim) if t_sim > 0 else None,
        "files": {"events": "events.h5", "event_frame": "event_frame.png"},
        "png_window_us": [max(t_png0, 0), (n_frames - 1) * frame_us],
    }
    atomic_write_json(out / "summary.json", summary)
    ratio = f"{n_on / n_off:.2f}" if n_off else "inf"
    print(f"simbench demo: {width}x{height}, {n_frames} frames every {frame_us} µs ({sim_s:.3f} s), "
          f"DVS preset {args.dvs}, seed {args.seed}")
    print(f"  events: {n_total} ({n_on} ON / {n_off} OFF, ON/OFF ratio {ratio}), "
          f"rate {n_total / sim_s / 1e6:.3f} Mev/s of sensor time")
    print(f"  timings: frames {t_gen:.2f} s, simulator {t_sim:.2f} s "
          f"({n_frames / max(t_sim, 1e-9):.0f} frames/s), writing {t_write:.2f} s")
    print(f"  wrote {events_path}, {out / 'event_frame.png'}, {out / 'summary.json'}")
    return 0
