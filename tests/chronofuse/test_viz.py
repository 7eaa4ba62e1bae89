"""`chronofuse.viz`: event colours (latest event wins), histogram frames, box outlines on the box's pixels."""

from __future__ import annotations

import numpy as np

from chronofuse.io import BBOX_DTYPE, make_events
from chronofuse.viz import (
    BACKGROUND_BGR,
    CLASS_BGR,
    GT_BGR,
    OFF_BGR,
    ON_BGR,
    PRED_BGR,
    draw_boxes,
    draw_truth_and_predictions,
    event_frame,
    histogram_frame,
)


def test_event_frame_latest_event_wins():
    # pixel (0, 1): ON at t=5 then OFF at t=2 listed later: the latest in time (ON) wins
    ev = make_events([1, 5, 2, 3], [0, 1, 1, 2], [0, 0, 0, 1], [1, 1, 0, 0])
    img = event_frame(ev, 2, 3)
    assert tuple(img[0, 0]) == ON_BGR and tuple(img[0, 1]) == ON_BGR and tuple(img[1, 2]) == OFF_BGR
    assert tuple(img[1, 0]) == BACKGROUND_BGR
    assert tuple(event_frame(ev, 2, 3, rgb=True)[1, 2]) == OFF_BGR[::-1]


def test_histogram_frame_on_over_off():
    hist = np.zeros((4, 2, 2), np.uint8)       # 2 bins: channels 0-1 OFF, 2-3 ON
    hist[1, 0, 0] = hist[3, 0, 0] = 1           # both polarities: ON
    hist[0, 1, 1] = 2
    img = histogram_frame(hist)
    assert tuple(img[0, 0]) == ON_BGR and tuple(img[1, 1]) == OFF_BGR and tuple(img[0, 1]) == BACKGROUND_BGR


def _box(x, y, w, h, c):
    b = np.zeros(1, BBOX_DTYPE)
    b["x"], b["y"], b["w"], b["h"], b["class_id"] = x, y, w, h, c
    return b


def test_box_outline_covers_the_box_pixels_in_its_class_colour():
    img = np.zeros((10, 10, 3), np.uint8)
    draw_boxes(img, _box(2, 3, 4, 2, 1))        # pixels x 2..5, y 3..4
    edge = np.all(img == CLASS_BGR[1], axis=-1)
    assert edge[3, 2] and edge[4, 5] and edge[3, 5] and not edge[3, 6] and not edge[5, 2] and edge.sum() == 8
    rows = np.zeros((12, 14, 3), np.uint8)     # (K, 4) rows at scale 2: pixels x 4..11, y 6..9, then 1 px out
    draw_boxes(rows, np.array([[2, 3, 4, 2]], np.float32), (1, 2, 3), scale=2.0, margin=1)
    edge = np.all(rows == (1, 2, 3), axis=-1)
    assert edge[5, 3] and edge[10, 12] and not edge[6, 4] and edge.sum() == 2 * (10 + 6) - 4


def test_truth_and_predictions_are_apart_and_the_input_untouched():
    img = np.zeros((20, 20, 3), np.uint8)
    out = draw_truth_and_predictions(img, _box(8, 8, 4, 4, 0), _box(8, 8, 4, 4, 0), rgb=True)
    assert not img.any()
    assert tuple(out[5, 5]) == GT_BGR[::-1] and tuple(out[7, 7]) == PRED_BGR[::-1] and not out[9, 9].any()
