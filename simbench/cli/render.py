"""`simbench render`: render a scene to an mp4 preview with ground-truth boxes (headless, EGL).

    simbench render --scene drones --speed 2 --duration 3 --seed 0 --out preview.mp4 [--resolution 640x480]

Frames are rendered at `--fps` (video rate, default 30 Hz) in simulated time; boxes are the labels at each frame
time, coloured by class (`chronofuse.viz`: green = drone, orange = bird, magenta = insect). Prints the number of
frames rendered and frames/s.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from chronofuse.errors import InputError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", default="drones", help="built-in scene name or path to a scene YAML (default drones)")
    p.add_argument("--speed", type=float, default=1.0, help="speed multiplier k > 0 (default 1)")
    p.add_argument("--duration", type=float, default=3.0, help="simulated duration in seconds (default 3)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    p.add_argument("--out", default="preview.mp4", help="output video path (.mp4, default preview.mp4)")
    p.add_argument("--resolution", default="320x240", help="WxH: 320x240 (default), 640x480, 1280x720, ...")
    p.add_argument("--fps", type=float, default=30.0, help="video frame rate in simulated time (Hz, default 30)")
    p.add_argument("--no-boxes", action="store_true", help="do not draw ground-truth boxes (faster)")


def run(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from chronofuse.fileio import atomic_path
    from chronofuse.viz import draw_boxes
    from simbench.generate.config import parse_resolution
    from simbench.sequence import SequenceSource

    w, h = parse_resolution(args.resolution)
    if not (args.duration > 0 and np.isfinite(args.duration)):
        raise InputError(f"--duration: must be a positive number of seconds, got {args.duration}")
    if not (args.fps > 0 and np.isfinite(args.fps)):
        raise InputError(f"--fps: must be positive, got {args.fps}")
    if not (args.speed > 0 and np.isfinite(args.speed)):
        raise InputError(f"--speed: must be positive, got {args.speed}")
    if args.seed < 0:
        raise InputError(f"--seed: must be non-negative, got {args.seed}")
    out = Path(args.out)
    if out.suffix.lower() != ".mp4":
        raise InputError(f"--out: expected a .mp4 path, got {str(out)!r}")
    if not out.parent.exists():
        raise InputError(f"--out: folder {str(out.parent)!r} does not exist")
    dur_us = int(round(args.duration * 1e6))
    times = np.arange(0, dur_us, 1e6 / args.fps).round().astype(np.int64)
    tmp = atomic_path(out)
    tmp_mp4 = tmp.with_name(tmp.name + ".mp4")
    os.replace(tmp, tmp_mp4)
    os.chmod(tmp_mp4, 0o644)
    t0 = time.perf_counter()
    n_boxes = 0
    try:
        with SequenceSource(args.scene, seed=args.seed, speed=args.speed, width=w, height=h,
                            duration_us=dur_us) as src:
            writer = cv2.VideoWriter(str(tmp_mp4), cv2.VideoWriter_fourcc(*"mp4v"), float(args.fps), (w, h))
            if not writer.isOpened():
                raise RuntimeError("OpenCV could not open an mp4v VideoWriter")
            for t in times:
                frame = src.render(int(t), rgb=True).rgb[..., ::-1].copy()
                if not args.no_boxes:
                    boxes = src.labels(int(t))
                    draw_boxes(frame, boxes)
                    n_boxes += len(boxes)
                writer.write(frame)
            writer.release()
        os.replace(tmp_mp4, out)
    finally:
        tmp_mp4.unlink(missing_ok=True)
    dt = time.perf_counter() - t0
    print(f"rendered {len(times)} frames ({w}x{h}, scene {args.scene}, speed {args.speed:g}x, {n_boxes} boxes) "
          f"in {dt:.2f} s: {len(times) / dt:.1f} frames/s (incl. labels) -> {out}")
    return 0
