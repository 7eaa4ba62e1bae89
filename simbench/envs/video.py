"""One short mp4 of an interception episode (``simbench intercept-bench --video``), written with OpenCV (mp4v).

Each frame (one env step): left, the event view of the step's window with the boxes *available* to the pursuer at
t (predictions) and the ground truth at t (`chronofuse.viz` colours); right, a top view (world x, y; m) of the
interceptor's (white) and the target's (orange) trajectories up to t.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from chronofuse.errors import InputError
from chronofuse.viz import draw_truth_and_predictions, histogram_frame

TOP_PX = 288


def write_video(trace: list[dict], path: Path, title: str, fps: float = 15.0) -> dict:
    """Write the steps of `trace` (`simbench.envs.episode.run_one(record=True)`) as an mp4; returns {frames, width,
    height}. Atomic (temp file, then rename)."""
    import cv2

    if not trace:
        raise InputError(f"{path}: no steps to draw")
    h, w = trace[0]["events"].shape[1:]
    P = np.array([s["interceptor_m"][:2] for s in trace] + [s["target_m"][:2] for s in trace])
    lo, hi = P.min(0) - 2.0, P.max(0) + 2.0
    span = float(max(hi - lo))
    top_w = TOP_PX

    def to_px(p):
        q = (np.asarray(p[:2]) - lo) / span * (top_w - 20) + 10
        return int(q[0]), int(top_w - q[1])

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".tmp-{path.stem}.mp4")
    H = max(h, top_w)
    vw = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w + top_w, H))
    if not vw.isOpened():
        raise InputError(f"{path}: OpenCV cannot open an mp4 writer")
    try:
        for i, s in enumerate(trace):
            frame = np.zeros((H, w + top_w, 3), np.uint8)
            frame[:h, :w] = draw_truth_and_predictions(histogram_frame(s["events"]), s["gt"], s["det"])
            top = frame[:top_w, w:]
            for j in range(1, i + 1):
                cv2.line(top, to_px(trace[j - 1]["interceptor_m"]), to_px(trace[j]["interceptor_m"]),
                         (230, 230, 230), 1)
                cv2.line(top, to_px(trace[j - 1]["target_m"]), to_px(trace[j]["target_m"]), (0, 150, 255), 1)
            cv2.putText(frame, f"{title}  t={s['t_us'] / 1e6:.2f}s", (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.38,
                        (220, 220, 220), 1, cv2.LINE_AA)
            cv2.putText(frame, "top view (x, y)", (w + 4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (220, 220, 220), 1,
                        cv2.LINE_AA)
            vw.write(frame)
    finally:
        vw.release()
    tmp.replace(path)
    return {"frames": len(trace), "width": w + top_w, "height": H}
