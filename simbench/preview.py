"""`simbench preview`: a sequence's events as video frames (ON/OFF colours) with its boxes, via OpenCV.

Frame i shows the events of ``(t_i − window, t_i]`` (t_i = start + (i+1)/fps) and the boxes of the latest label
time ≤ t_i, coloured by class, in the colours of `chronofuse.viz`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from chronofuse.datasets import load_sequence
from chronofuse.errors import InputError
from chronofuse.viz import draw_boxes, event_frame


def render_preview(seq_path: str | Path, out: str | Path, fps: float = 30.0, window_ms: float | None = None,
                   start_s: float = 0.0, duration_s: float | None = None, scale: int = 2) -> dict[str, Any]:
    """Write an mp4 (``mp4v``) preview of one sequence folder; returns ``{"frames", "width", "height"}``."""
    if fps <= 0 or scale < 1:
        raise InputError(f"need fps > 0 and scale >= 1 (got {fps}, {scale})")
    out = Path(out)
    with load_sequence(seq_path, format="simbench") as seq:
        h, w = seq.height, seq.width
        step = 1e6 / fps
        window = int(round(window_ms * 1000)) if window_ms else int(round(step))
        t0 = int(round(start_s * 1e6))
        t_end = seq.duration_us if duration_s is None else min(seq.duration_us, t0 + int(round(duration_s * 1e6)))
        n = max(int(np.floor((t_end - t0) / step + 1e-6)), 0)
        if n == 0:
            raise InputError(f"{seq_path}: nothing to preview between {t0} and {t_end} µs")
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f".tmp-{out.stem}.mp4")
        vw = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w * scale, h * scale))
        if not vw.isOpened():
            raise InputError(f"{out}: OpenCV cannot open an mp4 writer")
        lab = seq.labels
        lt = np.unique(lab["t"])
        try:
            for i in range(n):
                t = t0 + int(round((i + 1) * step))
                ev = seq.read_events(t - window + 1, t + 1)
                img = event_frame(ev, h, w)
                if scale > 1:
                    img = cv2.resize(img, (w * scale, h * scale), interpolation=cv2.INTER_NEAREST)
                j = np.searchsorted(lt, t, side="right") - 1
                if j >= 0:
                    draw_boxes(img, lab[lab["t"] == lt[j]], scale=scale, class_names=seq.class_names)
                cv2.putText(img, f"t={t / 1e6:.3f}s", (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (200, 200, 200), 1,
                            cv2.LINE_AA)
                vw.write(img)
        finally:
            vw.release()
        tmp.replace(out)
    return {"frames": n, "width": w * scale, "height": h * scale, "out": str(out)}
