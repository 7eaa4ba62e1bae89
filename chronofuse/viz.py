"""Pictures of events and boxes for people (OpenCV, uint8 BGR unless ``rgb=True``): one colour scheme everywhere.

Events: ON (p = 1) blue, OFF (p = 0) red on a dark background; a pixel shows its latest event (`event_frame`) or,
from a stacked histogram where the order is gone, ON over OFF (`histogram_frame`). Boxes (``BBOX_DTYPE`` fields
x, y, w, h in px, or (K, 4) x, y, w, h rows) are 1-px outlines of the pixels ``[x, x + w) × [y, y + h)``, coloured
by class (`CLASS_BGR`) or by role (`GT_BGR` ground truth, `PRED_BGR` predictions). Used by `simbench demo`,
`simbench preview`, `simbench render`, the gym envs' ``rgb_array`` renders and the interception videos; never for
data.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["BACKGROUND_BGR", "CLASS_BGR", "GT_BGR", "OFF_BGR", "ON_BGR", "PRED_BGR", "draw_boxes",
           "draw_truth_and_predictions", "event_frame", "histogram_frame"]

#: event colours and background (BGR)
ON_BGR = (255, 150, 30)
OFF_BGR = (40, 40, 235)
BACKGROUND_BGR = (20, 20, 20)
#: box colour of class id c: CLASS_BGR[c % 3] (drone green, bird orange, insect magenta)
CLASS_BGR = ((60, 220, 60), (0, 150, 255), (255, 0, 255))
#: box colours of ground truth and predictions when both are drawn
GT_BGR = (60, 220, 60)
PRED_BGR = (60, 60, 255)

Colour = tuple[int, int, int]


def _order(colour: Colour, rgb: bool) -> Colour:
    return (colour[2], colour[1], colour[0]) if rgb else colour


def _canvas(height: int, width: int, rgb: bool) -> np.ndarray:
    img = np.empty((height, width, 3), np.uint8)
    img[:] = _order(BACKGROUND_BGR, rgb)
    return img


def event_frame(events: np.ndarray, height: int, width: int, rgb: bool = False) -> np.ndarray:
    """(H, W, 3) uint8 image of `events` (fields x, y, t, p): background, each pixel in the colour of its latest
    event (ties in t: the later one in the array)."""
    img = _canvas(height, width, rgb)
    if events.size:
        order = np.argsort(events["t"], kind="stable")
        on = events["p"][order][:, None] == 1
        img[events["y"][order], events["x"][order]] = np.where(on, np.array(_order(ON_BGR, rgb), np.uint8),
                                                               np.array(_order(OFF_BGR, rgb), np.uint8))
    return img


def histogram_frame(hist: np.ndarray, rgb: bool = False) -> np.ndarray:
    """(H, W, 3) uint8 image of a stacked histogram (2·B, H, W): OFF bins first, then ON (the RVT layout of
    `chronofuse.representations`); a pixel with any ON count is ON, else with any OFF count OFF."""
    nb = hist.shape[0] // 2
    off, on = hist[:nb].sum(0) > 0, hist[nb:].sum(0) > 0
    img = _canvas(hist.shape[1], hist.shape[2], rgb)
    img[off] = _order(OFF_BGR, rgb)
    img[on] = _order(ON_BGR, rgb)
    return img


def _xywh(boxes: np.ndarray) -> np.ndarray:
    """(K, 4) float64 x, y, w, h of structured boxes or of (K, ≥ 4) rows."""
    if boxes.dtype.names:
        return np.stack([boxes[f].astype(np.float64) for f in ("x", "y", "w", "h")], axis=-1).reshape(-1, 4)
    return np.asarray(boxes, np.float64).reshape(-1, boxes.shape[-1] if boxes.size else 4)[:, :4]


def draw_boxes(img: np.ndarray, boxes: np.ndarray, colour: Colour | None = None, scale: float = 1.0,
               margin: int = 0, class_names: Sequence[str] | None = None, rgb: bool = False) -> np.ndarray:
    """Draw `boxes` (px of the sensor) onto `img` in place and return it.

    `colour` None colours each box by its ``class_id`` (`CLASS_BGR`; structured boxes only, else class 0). The
    outline of the pixels ``[x, x + w) × [y, y + h)`` is drawn at `scale` (image px per sensor px), grown by
    `margin` px on every side (to keep two sets of boxes apart). `class_names` adds a label
    ``<class name> <track_id>`` above each box. `rgb` reads the colours as RGB (an RGB image)."""
    import cv2

    if not len(boxes):
        return img
    xywh = _xywh(boxes)
    cls = boxes["class_id"].astype(int) if boxes.dtype.names and "class_id" in boxes.dtype.names \
        else np.zeros(len(xywh), int)
    for i, (x, y, w, h) in enumerate(xywh):
        col = _order(colour if colour is not None else CLASS_BGR[cls[i] % len(CLASS_BGR)], rgb)
        x0, y0 = int(round(x * scale)), int(round(y * scale))
        x1, y1 = max(int(round((x + w) * scale)) - 1, x0), max(int(round((y + h) * scale)) - 1, y0)
        cv2.rectangle(img, (x0 - margin, y0 - margin), (x1 + margin, y1 + margin), col, 1)
        if class_names is not None:
            c = cls[i]
            name = class_names[c] if 0 <= c < len(class_names) else str(c)
            track = f" {int(boxes['track_id'][i])}" if boxes.dtype.names and "track_id" in boxes.dtype.names else ""
            cv2.putText(img, f"{name}{track}", (x0, max(y0 - margin - 3, 8)), cv2.FONT_HERSHEY_SIMPLEX, 0.35, col,
                        1, cv2.LINE_AA)
    return img


def draw_truth_and_predictions(img: np.ndarray, gt: np.ndarray, pred: np.ndarray, rgb: bool = False) -> np.ndarray:
    """Copy of an (H, W, 3) uint8 image with the ground-truth boxes (`GT_BGR`, 3 px outside the box) and the
    predicted ones (`PRED_BGR`, 1 px outside), so neither hides the object's own pixels."""
    out = np.ascontiguousarray(img.copy())
    draw_boxes(out, gt, GT_BGR, margin=3, rgb=rgb)
    return draw_boxes(out, pred, PRED_BGR, margin=1, rgb=rgb)
