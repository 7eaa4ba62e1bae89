"""Scene configs (loading, validation) and motion kinematics (no rendering)."""

from __future__ import annotations

import numpy as np
import pytest

from chronofuse.errors import InputError
from simbench.motion import (
    DRONE_LIMITS,
    CameraRig,
    DroneTrajectory,
    FlapCycle,
    View,
    bird_trajectory,
    insect_trajectory,
    mat2quat,
)
from simbench.scenes import CameraConfig, SceneConfig, list_scenes, load_scene, scene_from_dict

BUILTIN = ["birds", "drones", "insects", "intercept", "mixed"]


def _view() -> View:
    rig = CameraRig(CameraConfig(), np.random.default_rng(0))
    pos, rot = rig.base()
    return View(pos, rot, np.tan(np.deg2rad(35)), np.tan(np.deg2rad(35)) * 0.75)


def test_builtin_scenes_load():
    assert set(BUILTIN) <= set(list_scenes())
    for name in BUILTIN:
        cfg = load_scene(name)
        assert isinstance(cfg, SceneConfig) and cfg.name == name and cfg.objects


def test_unknown_scene_is_input_error():
    with pytest.raises(InputError, match="unknown scene 'nosuchscene'"):
        load_scene("nosuchscene")


@pytest.mark.parametrize("text, field, value", [
    ("camera:\n  rig: spinning\n", "camera.rig", "spinning"),
    ("light: moonlight\n", "light", "moonlight"),
    ("objects:\n  - cls: dragon\n", "objects[0].cls", "dragon"),
    ("objects:\n  - cls: drone\n    count: [3, 1]\n", "objects[0].count", "[3, 1]"),
    ("objects:\n  - cls: drone\n    archetypes: [blimp]\n", "objects[0].archetypes", "blimp"),
    ("camera:\n  hfov_deg: fast\n", "camera.hfov_deg", "fast"),
    ("labels:\n  min_visible_fraction: 2.0\n", "labels.min_visible_fraction", "2.0"),
])
def test_bad_field_names_field_and_value(tmp_path, text, field, value):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(InputError) as ei:
        load_scene(str(p))
    msg = str(ei.value)
    assert "\n" not in msg and f"'{field}'" in msg and value in msg, msg


def test_unknown_field_named(tmp_path):
    p = tmp_path / "typo.yaml"
    p.write_text("camera:\n  rgi: static\n")
    with pytest.raises(InputError, match="unknown field 'camera.rgi'"):
        load_scene(p)


def test_user_scene_file_and_dict(tmp_path):
    p = tmp_path / "myscene.yaml"
    p.write_text("objects:\n  - cls: bird\n    count: 2\ncamera:\n  rig: handheld\n")
    cfg = load_scene(p)
    assert cfg.name == "myscene" and cfg.objects[0].count == (2, 2) and cfg.camera.rig == "handheld"
    assert scene_from_dict(cfg.to_dict()) == cfg


def test_mat2quat_matches_scipy():
    from scipy.spatial.transform import Rotation
    r = Rotation.random(200, random_state=1)
    q = mat2quat(r.as_matrix())
    ref = r.as_quat()[:, [3, 0, 1, 2]]
    ref *= np.sign(ref[:, :1])
    np.testing.assert_allclose(q, ref, atol=1e-12)


def test_drone_respects_speed_and_accel_limits():
    for arch in ("whoop", "tello", "camera"):
        tr = DroneTrajectory(np.random.default_rng(3), _view(), 0.2, arch, (1.5, 8.0), 0.8, horizon_s=20.0)
        t = np.linspace(0, 20, 20001)
        _, vel, acc, _ = tr.state(t)
        vmax, amax, _, _ = DRONE_LIMITS[arch]
        jit_v = np.sum(tr.jit_a * 2 * np.pi * tr.jit_f)      # bound on the hover-jitter contribution
        jit_a = np.sum(tr.jit_a * (2 * np.pi * tr.jit_f) ** 2)
        assert np.linalg.norm(vel, axis=1).max() <= vmax + jit_v + 1e-9
        assert np.linalg.norm(acc, axis=1).max() <= amax + jit_a + 1e-9
        assert np.linalg.norm(vel, axis=1).max() > 0.3 * vmax  # it does dash


@pytest.mark.parametrize("make", [bird_trajectory, insect_trajectory])
def test_spline_derivatives_match_finite_differences(make):
    tr = make(np.random.default_rng(5), _view(), 0.3 if make is bird_trajectory else 0.02, (1.5, 6.0), 0.8, 5.0)
    t = np.linspace(0.1, 4.9, 97)
    h = 1e-5
    p0, v, a, q = tr.state(t)
    pp, _, _, _ = tr.state(t + h)
    pm, _, _, _ = tr.state(t - h)
    np.testing.assert_allclose((pp - pm) / (2 * h), v, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose((pp - 2 * p0 + pm) / h**2, a, rtol=1e-2, atol=1e-2)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)


def test_trajectory_prefix_independent_of_horizon():
    """A longer horizon (larger k x duration) extends the same trajectory: same seed -> same scene for every k."""
    for make in (bird_trajectory, insect_trajectory):
        a = make(np.random.default_rng(9), _view(), 0.3, (1.5, 6.0), 0.8, 3.0)
        b = make(np.random.default_rng(9), _view(), 0.3, (1.5, 6.0), 0.8, 12.0)
        t = np.linspace(0, 2.5, 50)
        np.testing.assert_array_equal(a.state(t)[0], b.state(t)[0])
    a = DroneTrajectory(np.random.default_rng(9), _view(), 0.2, "tello", (1.5, 8), 0.8, 3.0)
    b = DroneTrajectory(np.random.default_rng(9), _view(), 0.2, "tello", (1.5, 8), 0.8, 12.0)
    t = np.linspace(0, 2.5, 50)
    np.testing.assert_array_equal(a.state(t)[0], b.state(t)[0])


def test_flap_cycle_glides_and_amplitude():
    f = FlapCycle(np.random.default_rng(2), flap_hz=4.0, glide=0.5, horizon_s=20.0)
    t = np.linspace(0, 20, 200001)
    ang = f.angle(t)
    assert np.abs(ang - f.dihedral).max() <= f.amp + 1e-9
    env = f.envelope(t)
    assert env.min() == pytest.approx(0.0, abs=1e-9) and env.max() == pytest.approx(1.0)
    # dominant frequency of the wing angle is the flap frequency
    spec = np.abs(np.fft.rfft(ang - ang.mean()))
    freqs = np.fft.rfftfreq(t.size, t[1] - t[0])
    assert abs(freqs[np.argmax(spec)] - 4.0) < 0.1


def test_camera_rigs():
    for rig in ("static", "pan_tilt", "handheld", "moving"):
        r = CameraRig(CameraConfig(rig=rig), np.random.default_rng(0))
        pos, rot = r.pose(np.linspace(0, 5, 11))
        moved = np.ptp(pos, axis=0).max() + np.ptp(rot.as_rotvec(), axis=0).max()
        assert (moved == 0) == (rig == "static"), rig
