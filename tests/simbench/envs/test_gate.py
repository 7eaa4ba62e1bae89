"""`simbench.envs.agents.GatedDetector`: the track gate every bench agent's detector runs behind. A box whose
position the target cannot have reached is dropped (a higher-scoring clutter box loses to the target's own box),
a consistent track passes every step, and after `reacquire_s` without a passing box the best box is taken again."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from chronofuse.errors import InputError
from chronofuse.io import BBOX_DTYPE
from simbench.envs.agents import GatedDetector

INTR = (866.0, 866.0, 192.0, 144.0)   # 384 x 288 px, 25° lens
RADIUS = 0.175


def _boxes(*rows):
    out = np.zeros(len(rows), BBOX_DTYPE)
    for i, (x, y, w, h, score) in enumerate(rows):
        out[i] = (0, x, y, w, h, 0, i, score)
    return out


class _Scripted:
    latency_us, horizon_us = 33333, 0

    def __init__(self, script):
        self.script = script

    def reset(self):
        pass

    def __call__(self, hist, t_us, gt):
        return self.script[t_us]


def _gate(script, **kw):
    g = GatedDetector(_Scripted(script), **kw)
    g.bind_camera(lambda t: (np.zeros(3), Rotation.identity()), INTR, (384, 288), RADIUS)
    g.reset()
    return g


def test_clutter_loses_to_the_reachable_box_and_the_track_passes():
    target = (189, 141, 6, 6, 0.3)                       # ≈ 50 m away by its size, on the optical axis
    clutter = (10, 200, 96, 40, 0.6)                     # a few metres away by its size, off the axis
    dt = 33333
    script = {0: _boxes(target), dt: _boxes(clutter, (190, 141, 6, 6, 0.3)), 2 * dt: _boxes((191, 142, 5, 5, 0.2))}
    g = _gate(script)
    assert g(None, 0, None)["x"].tolist() == [189]
    got = g(None, dt, None)
    assert got.size == 1 and got["x"][0] == 190           # the clutter box scored higher and is dropped
    assert g(None, 2 * dt, None)["x"].tolist() == [191]   # size jitter 6 -> 5 px passes


def test_only_clutter_is_dropped_until_reacquisition():
    dt = 33333
    script = {0: _boxes((189, 141, 6, 6, 0.3))}
    script.update({k * dt: _boxes((10, 200, 96, 40, 0.6)) for k in range(1, 40)})
    g = _gate(script, reacquire_s=1.0)
    g(None, 0, None)
    passed = [k for k in range(1, 40) if g(None, k * dt, None).size]
    # 3 m away by its size against 50 m: out of reach until (50 m - 60 m/s * t - 0.5 m) / 3 <= 3.2 m (t ≈ 0.66 s),
    # and re-acquired after 1 s at the latest; then the gate tracks the new object
    assert passed and 15 <= passed[0] <= 31 and passed == list(range(passed[0], 40))


def test_bad_settings_are_errors():
    with pytest.raises(InputError):
        GatedDetector(_Scripted({}), range_ratio=0.5)
    with pytest.raises(InputError):
        GatedDetector(_Scripted({}))(None, 0, None)        # no camera bound
