"""`SequenceSource`: one synthetic sequence (scene + seed + speed k) rendered at any time, with exact labels.

    src = SequenceSource(scene="mixed", seed=3, speed=2.0, width=320, height=240, duration_us=10_000_000)
    for t in src.sample_times(lambda_px=1.0): frame = src.render(t).luminance   # -> EventSimulator.feed
    boxes = src.labels(t_us)                                                  # BBOX_DTYPE

State at time t (µs) is a closed-form function of t (objects at object time k·t, camera at t), set kinematically
(qpos + mj_kinematics, no dynamics), so frames are deterministic and independent of the query order.

Adaptive sampling (`sample_times`): the next render time t' is the largest with no *key point* moving more than
λ px in the image between t and t'. Static rig: t' is a multiple of 1/max_hz and the bound is checked from the
exact closed-form state at every such grid time in (t, t'] (`_grid_times`). Moving rig: it is checked at every
time of a 24-point geometric ladder of steps in [1/max_hz, 1/min_hz] (the step is the longest ladder prefix that
passes), then refined linearly between the last pass and the first failure. Either way oscillations (wing beats)
inside a step are caught at the checked times. Key points: the 8 bounding-box corners of every rigid geom of every
object (bird wings included, so wing tips bound the flap phase step), and, when the camera moves, the scene points
hit by a 12x9 grid of rays (sky: points at infinity). Propeller and insect-wing discs are excluded from the
displacement bound (their centres move with the body); instead their flicker phase advances at most
1/`flicker_steps` cycle per render.
Rates are clamped to [min_hz, max_hz]; steps forced by max_hz are counted in `sampling_stats`.
"""

from __future__ import annotations

import os
import zlib
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from simbench.render import (CULL_MARGIN_PX, FrameRenderer, Intrinsics, RenderSettings, camera_world_to_cv,
                             rgb_to_luminance)

import mujoco

from chronofuse.errors import InputError
from chronofuse.units import label_grid
from simbench import assets as A
from simbench import labels as L
from simbench.motion import (CameraRig, DroneTrajectory, FlapCycle, Trajectory, View, axis_angle_mat,
                             bird_trajectory, flicker_alpha, insect_trajectory)
from simbench.scenes import CLASS_IDS, SceneConfig, load_scene

GENERATOR_VERSION = "simbench-sequence-2"
#: rig frame (x forward, y left, z up) -> OpenCV camera frame (x right, y down, z forward)
_RIG_TO_CV = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
_FAR = np.array([0.0, 0.0, -1.0e4])
#: incremental frames: two dirty rectangles are re-rendered as one when that adds at most this many pixels (one
#: render's fixed cost — scene set-up, sky, read-back sync — is about that many pixels' worth on llvmpipe)
REGION_SLACK_PX = 2048
#: grid times per vectorised key-point evaluation of the grid sampler (`SequenceSource._grid_times`)
GRID_WINDOW = 1024


@dataclass
class RenderResult:
    """A rendered frame: `luminance` (H, W) float32 linear [0, 1]; `rgb` (H, W, 3) uint8 sRGB or None."""

    t_us: int
    luminance: np.ndarray
    rgb: np.ndarray | None = None


@dataclass
class _Obj:
    spec: A.ObjectSpec
    traj: Trajectory
    flap: FlapCycle | None
    flicker_phases: np.ndarray
    body_id: int = -1
    qadr: int = -1
    wing_qadr: tuple[int, ...] = ()
    geoms: np.ndarray = None          # all geom ids
    rigid: np.ndarray = None          # non-flicker geom ids
    flicker: np.ndarray = None        # flicker geom ids
    surf: list = None                 # local surface points per geom (all geoms)
    corners: list = None              # local bbox corners per rigid geom


def _check_pos(name: str, v, kind=float, allow_zero=False):
    try:
        x = kind(v)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, got {v!r}") from None
    if not np.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        raise InputError(f"{name}: must be {'non-negative' if allow_zero else 'positive'}, got {v!r}")
    return x


class SequenceSource:
    """One sequence: scene `scene` with random layout from `seed`, object motion `speed` x faster.

    Args:
        scene: a built-in scene name, a YAML path or a `SceneConfig`.
        seed: integer seed; all randomness (layout, appearance, trajectories, camera) derives from it.
        speed: speed multiplier k > 0 (object motion, flapping, propeller flicker k x faster; camera unchanged).
        width, height: image size (px); duration_us: sequence length (µs); label_hz: label rate (Hz).
        render: `RenderSettings` (defaults: no shadows/reflections/MSAA).
    """

    def __init__(self, scene: str | os.PathLike | SceneConfig = "mixed", seed: int = 0, speed: float = 1.0,
                 width: int = 320, height: int = 240, duration_us: int = 10_000_000, label_hz: float = 60.0,
                 render: RenderSettings | None = None):
        self.cfg = load_scene(scene)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InputError(f"seed: expected a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        self.speed = _check_pos("speed", speed)
        self.width = int(_check_pos("width", width, int))
        self.height = int(_check_pos("height", height, int))
        if self.width < 8 or self.height < 8 or self.width > 4096 or self.height > 4096:
            raise InputError(f"resolution {width}x{height}: each side must be in [8, 4096] px")
        self.duration_us = int(_check_pos("duration_us", duration_us, int))
        self.label_hz = _check_pos("label_hz", label_hz)
        self.settings = render or RenderSettings()
        self.intr = Intrinsics.from_fov(self.width, self.height, self.cfg.camera.hfov_deg)

        self._root_entropy = [self.seed, zlib.crc32(self.cfg.name.encode()), 0x5EB]
        root = np.random.SeedSequence(self._root_entropy)
        s_layout, s_scenery, s_camera, s_motion = root.spawn(4)
        rng = np.random.default_rng(s_layout)
        light = self.cfg.light
        if light == "random":
            light = str(rng.choice(["day", "overcast", "dusk"]))
        self.light = light
        specs: list[A.ObjectSpec] = []
        groups: list = []
        for g in self.cfg.objects:
            for _ in range(int(rng.integers(g.count[0], g.count[1] + 1))):
                specs.append(A.sample_object(len(specs) + 1, g.cls, g.archetypes, rng))
                groups.append(g)
        self.rig = CameraRig(self.cfg.camera, np.random.default_rng(s_camera))
        bpos, brot = self.rig.base()
        # waypoints use a fixed 4:3 reference aspect so the scene does not depend on the resolution
        th = np.tan(np.deg2rad(self.cfg.camera.hfov_deg) / 2)
        view = View(bpos, brot, th, th * 0.75)
        horizon = self.speed * self.duration_us * 1e-6 + 2.0
        self._objs: list[_Obj] = []
        streams = s_motion.spawn(max(1, len(specs)))
        for spec, g, ss in zip(specs, groups, streams):
            r_path, r_flap, r_flk = (np.random.default_rng(s) for s in ss.spawn(3))
            if spec.cls == "drone":
                tr = DroneTrajectory(r_path, view, spec.size_m, spec.archetype, g.apparent_size_deg,
                                     g.in_view_fraction, horizon, g.speed_scale)
            elif spec.cls == "bird":
                tr = bird_trajectory(r_path, view, spec.size_m, g.apparent_size_deg, g.in_view_fraction, horizon,
                                     g.speed_scale)
            else:
                tr = insect_trajectory(r_path, view, spec.size_m, g.apparent_size_deg, g.in_view_fraction,
                                       horizon, g.speed_scale)
            flap = FlapCycle(r_flap, spec.flap_hz, spec.glide, horizon) if spec.cls == "bird" else None
            nflk = 4 if spec.cls == "drone" else 2
            self._objs.append(_Obj(spec, tr, flap, r_flk.uniform(0, 2 * np.pi, nflk)))
        cam = self.cfg.camera
        range_m = cam.platform_range_m if cam.rig == "moving" else 0.0
        pan = cam.pan_deg if cam.rig == "pan_tilt" else 0.0
        self.scenery = A.build_scenery(self.cfg.background, light, np.random.default_rng(s_scenery), pan, range_m)
        self.xml = A.scene_mjcf(self.scenery, specs, self.intr.vfov_deg)
        self.model = mujoco.MjModel.from_xml_string(self.xml, self.scenery.files)
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)
        self._index()
        self._build_keypoint_model()
        self._static_data = mujoco.MjData(self.model)   # scenery never moves: one kinematics pass for ray casts
        mujoco.mj_kinematics(self.model, self._static_data)
        self.renderer = FrameRenderer(self.model, self.width, self.height, self.settings)
        #: static rig: re-render only the pixels the objects can have changed since the previous frame
        self.incremental_render = True
        #: labels from as few, as small segmentation renders as give the same numbers (`_label_counts`)
        self.label_shortcuts = True
        #: static rig: sample on the 1/max_hz grid, checking every grid time (`_grid_times`); else the ladder
        self.grid_sampling = True
        self._background: tuple[np.ndarray, np.ndarray] | None = None
        self.sampling_stats: dict = {}

    # ------------------------------------------------------------------------------------------------ model index
    def _index(self) -> None:
        m = self.model
        self._rig_qadr = int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "rig_free")])
        self._cam_id = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "cam"))
        self.geom_to_obj = np.full(m.ngeom + 1, -1, np.int64)  # index -1 (background) maps to -1
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(m.ngeom)]
        for i, o in enumerate(self._objs):
            n = f"obj{i}"
            o.body_id = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n))
            o.qadr = int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{n}_free")])
            if o.spec.cls == "bird":
                o.wing_qadr = tuple(int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{n}_wing{s}")])
                                    for s in "LR")
            gids = np.array([g for g, nm in enumerate(names) if nm.startswith(n + "_")], np.int64)
            o.geoms = gids
            o.flicker = np.array([g for g in gids if names[g].startswith(n + "_flk")], np.int64)
            o.rigid = np.array([g for g in gids if not names[g].startswith(n + "_flk")], np.int64)
            o.surf = [L.geom_surface_points(int(m.geom_type[g]), m.geom_size[g]) for g in gids]
            o.corners = [L.geom_bbox_corners(int(m.geom_type[g]), m.geom_size[g]) for g in o.rigid]
            self.geom_to_obj[gids] = i
        self._flicker_base = {i: m.geom_rgba[o.flicker, 3].copy() for i, o in enumerate(self._objs)}
        self._flicker_all = np.concatenate([o.flicker for o in self._objs]) if self._objs else np.zeros(0, np.int64)
        self._prefetched: dict[int, int] = {}

    # ------------------------------------------------------------------------------------------------ state
    def _set_state(self, data: mujoco.MjData, t_us: int, camera_pose=None, hide: set[int] | None = None,
                   set_rgba: bool = True) -> None:
        """Set every body (and flicker opacity) to its state at time `t_us` and run kinematics."""
        row = self._prefetched.get(int(t_us)) if camera_pose is None and not hide else None
        if row is not None:  # the same closed-form state, evaluated for many times at once (`prefetch`)
            st = self._prefetch_arrays
            data.qpos[self._state_qadr] = st["qpos"][row]
            if set_rgba and self._flicker_all.size:
                self.model.geom_rgba[self._flicker_all, 3] = st["alpha"][row]
            mujoco.mj_kinematics(self.model, data)
            mujoco.mj_camlight(self.model, data)
            return
        t = t_us * 1e-6
        to = self.speed * t
        for i, o in enumerate(self._objs):
            pos, _, _, quat = o.traj.state(to)
            p = _FAR if hide and i in hide else pos[0]
            data.qpos[o.qadr:o.qadr + 3] = p
            data.qpos[o.qadr + 3:o.qadr + 7] = quat[0]
            if o.flap is not None:
                a = float(o.flap.angle(to)[0])
                for q in o.wing_qadr:
                    data.qpos[q] = a
            if set_rgba and len(o.flicker):
                alpha = flicker_alpha(to, o.spec.flicker_hz, o.flicker_phases[:len(o.flicker)],
                                      base=float(self._flicker_base[i][0]))
                self.model.geom_rgba[o.flicker, 3] = alpha[0]
        if camera_pose is None:
            cpos, crot = self.rig.pose(t)
            cq = rotation_wxyz(crot)
            cpos = cpos[0]
        else:
            cpos, cq = _check_camera_pose(camera_pose)
        data.qpos[self._rig_qadr:self._rig_qadr + 3] = cpos
        data.qpos[self._rig_qadr + 3:self._rig_qadr + 7] = cq
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_camlight(self.model, data)

    def prefetch(self, times_us) -> None:
        """Evaluate the state (object poses, wing angles, flicker opacities, rig pose) at every time of `times_us`
        (µs) at once, vectorised, so that `render` and `labels` at these times skip the per-time evaluation in
        Python. Replaces the previous prefetch; the state is the same closed-form function of t (up to
        floating-point rounding of the vectorised evaluation, ~1e-16 relative)."""
        t_us = np.unique(np.asarray(times_us, np.int64))
        if t_us.size and t_us[0] < 0:
            raise InputError(f"t_us: negative time {int(t_us[0])}")
        cols, vals, alphas = [], [], []
        to = self.speed * t_us * 1e-6
        for o in self._objs:
            pos, _, _, quat = o.traj.state(to)
            cols += list(range(o.qadr, o.qadr + 7))
            vals += [pos, quat]
            if o.flap is not None:
                a = o.flap.angle(to)
                cols += list(o.wing_qadr)
                vals += [np.repeat(a[:, None], len(o.wing_qadr), axis=1)]
        for i, o in enumerate(self._objs):
            if len(o.flicker):
                alphas.append(flicker_alpha(to, o.spec.flicker_hz, o.flicker_phases[:len(o.flicker)],
                                            base=float(self._flicker_base[i][0])))
        cpos, crot = self.rig.pose(t_us * 1e-6)
        q = np.atleast_2d(crot.as_quat())
        cols += list(range(self._rig_qadr, self._rig_qadr + 7))
        vals += [cpos, q[:, [3, 0, 1, 2]]]
        self._state_qadr = np.array(cols, np.int64)
        self._prefetch_arrays = {"qpos": np.concatenate(vals, axis=1),
                                 "alpha": np.concatenate(alphas, axis=1) if alphas else np.zeros((t_us.size, 0))}
        self._prefetched = {int(t): k for k, t in enumerate(t_us.tolist())}

    def _check_t(self, t_us) -> int:
        if isinstance(t_us, bool) or not isinstance(t_us, (int, np.integer)):
            raise InputError(f"t_us: expected an integer time in µs, got {t_us!r}")
        if t_us < 0:
            raise InputError(f"t_us: negative time {t_us}")
        return int(t_us)

    # ------------------------------------------------------------------------------------------------ rendering
    def render(self, t_us: int, rgb: bool = False, camera_pose=None) -> RenderResult:
        """Render the frame at `t_us` (µs). `camera_pose` = (pos (3,), quat wxyz (4,)) overrides the rig.

        Static rig (no `camera_pose`): only the objects move, so pixels outside the rectangles their geoms cover
        (`_geom_rects`) are those of the background (every geom but the objects', rendered once); the frame is the
        background with each of these rectangles rendered alone (`FrameRenderer.rgb_region`: an off-axis frustum
        through the rectangle, drawing only the geoms that reach it), its luminance updated there — a function of
        `t_us` alone, whatever was rendered before. A rectangle rendered alone equals the same pixels of a full
        render up to the rasteriser's rounding (`tests/test_render.py` bounds it); with `incremental_render` off
        every frame is a full render."""
        t_us = self._check_t(t_us)
        self._set_state(self.data, t_us, camera_pose)
        img, lum = self._frame(camera_pose)
        return RenderResult(t_us, lum, img.copy() if rgb else None)

    def _frame(self, camera_pose) -> tuple[np.ndarray, np.ndarray]:
        """(RGB (H, W, 3) uint8, luminance (H, W) float32) of the state in `self.data` (a fresh luminance array;
        the RGB may be a cached buffer). Static rig: the background frame (every geom but the objects', rendered
        once) with the rectangles the objects' geoms cover now re-rendered — a function of the time alone."""
        r = self.renderer
        reuse = (camera_pose is None and self.cfg.camera.rig == "static" and getattr(r, "cull", False)
                 and self.incremental_render)
        if not reuse:
            img = r.rgb(self.data)
            return img, rgb_to_luminance(img)
        m = self.model
        is_obj = self.geom_to_obj[:m.ngeom] >= 0
        if self._background is None:  # nothing of an object: the pixels no object reaches in any frame
            bg = r.rgb(self.data, keep=r.in_view(self.data) & ~is_obj).copy()
            self._background = (bg, rgb_to_luminance(bg))
        bg, bg_lum = self._background
        rect, _ = self._geom_rects(self.data)
        W, H = self.width, self.height
        cur = rect[is_obj]
        cur = cur[(cur[:, 0] < W) & (cur[:, 2] > 0) & (cur[:, 1] < H) & (cur[:, 3] > 0)]
        out, lum = bg.copy(), bg_lum.copy()
        if not cur.size:
            return out, lum
        box = np.stack([np.clip(np.floor(cur[:, 0]), 0, W), np.clip(np.floor(cur[:, 1]), 0, H),
                        np.clip(np.ceil(cur[:, 2]), 0, W), np.clip(np.ceil(cur[:, 3]), 0, H)], 1).astype(np.int64)
        box = _merge_boxes(box, REGION_SLACK_PX)
        # per rectangle: the geoms that reach it (objects in view, scenery overlapping it, planes that can show there)
        reach = ((rect[:, None, 0] < box[None, :, 2]) & (rect[:, None, 2] > box[None, :, 0]) &
                 (rect[:, None, 1] < box[None, :, 3]) & (rect[:, None, 3] > box[None, :, 1]))
        plane = np.flatnonzero(m.geom_type == int(mujoco.mjtGeom.mjGEOM_PLANE))
        for k, (u0, v0, u1, v1) in enumerate(box.tolist()):
            keep = reach[:, k] & r.in_view(self.data, region=(u0, v0, u1, v1))
            for p in plane:
                keep[p] = self._plane_may_show(p, box[k:k + 1])
            part = r.rgb_region(self.data, (u0, v0, u1, v1), keep=keep)
            out[v0:v1, u0:u1] = part
            lum[v0:v1, u0:u1] = rgb_to_luminance(part)
        return out, lum

    def _plane_may_show(self, p: int, boxes: np.ndarray) -> bool:
        """False when plane geom `p` provably covers no pixel of the pixel boxes (u0, v0, u1, v1): the camera is on
        its front side and every ray through the boxes' corners (widened by `CULL_MARGIN_PX`) points away from it
        (the ray direction's component along the normal is linear over a box, so the corners decide)."""
        d = self.data
        if np.any(self.model.geom_size[p, :2] == 0):  # an infinite plane also anchors MuJoCo's haze: always drawn
            return True
        nrm = d.geom_xmat[p].reshape(3, 3)[:, 2]
        if float((d.cam_xpos[self._cam_id] - d.geom_xpos[p]) @ nrm) <= 0:
            return True
        R, _ = self._cam(d)
        K, M = self.intr, CULL_MARGIN_PX
        b = boxes.astype(np.float64)
        us = np.concatenate([b[:, 0] - M, b[:, 2] + M, b[:, 0] - M, b[:, 2] + M])
        vs = np.concatenate([b[:, 1] - M, b[:, 1] - M, b[:, 3] + M, b[:, 3] + M])
        rays = np.stack([(us - K.cx) / K.fx, (vs - K.cy) / K.fy, np.ones_like(us)], axis=1) @ R  # world dirs
        return not bool(np.all(rays @ nrm > 1e-9))

    def segmentation(self, t_us: int, camera_pose=None) -> np.ndarray:
        """(H, W) int64 object index per pixel (-1 = background), objects numbered as in `meta['objects']`."""
        t_us = self._check_t(t_us)
        self._set_state(self.data, t_us, camera_pose)
        return self.geom_to_obj[self.renderer.segmentation(self.data)]

    # ------------------------------------------------------------------------------------------------ geometry
    def _cam(self, data) -> tuple[np.ndarray, np.ndarray]:
        return camera_world_to_cv(data, self._cam_id)

    def _amodal(self, data, i: int) -> tuple[np.ndarray, float]:
        """Amodal box (x, y, w, h) of object i and its minimum depth (m); NaN box if entirely behind the camera."""
        o = self._objs[i]
        R, c = self._cam(data)
        pts = (L.world_points(data, o.geoms, o.surf) - c) @ R.T
        front = pts[:, 2] > 1e-3
        if not front.any():
            return np.full(4, np.nan), float(pts[:, 2].max())
        uv, _ = self.intr.project(pts[front])
        x0, y0 = uv.min(axis=0)
        x1, y1 = uv.max(axis=0)
        return np.array([x0, y0, x1 - x0, y1 - y0]), float(pts[front, 2].min())

    def _keypoints(self, data) -> np.ndarray:
        """World key points of all objects' rigid geoms (bbox corners), (N, 3)."""
        pts = [L.world_points(data, o.rigid, o.corners) for o in self._objs]
        return np.concatenate(pts) if pts else np.zeros((0, 3))

    # ------------------------------------------------------------------------------------------------ labels
    def label_times(self) -> np.ndarray:
        """Label grid (int64 µs) at `label_hz` over [0, duration_us) (`chronofuse.units.label_grid`)."""
        return label_grid(self.duration_us, self.label_hz)

    def _geom_rects(self, data) -> tuple[np.ndarray, np.ndarray]:
        """(ngeom, 4) conservative pixel rectangles (u0, v0, u1, v1) of the geoms' bounding spheres (the projection
        of the sphere's bounding cube, widened by `CULL_MARGIN_PX`; infinite for planes and for spheres reaching
        the camera plane), and (ngeom, 2) the depth range (m, camera z) of those spheres."""
        m = self.model
        R, c = self._cam(data)
        p = (data.geom_xpos - c) @ R.T
        r = m.geom_rbound * (1 + 1e-6) + 1e-6
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        ok = (z - r > 1e-3) & (m.geom_type != int(mujoco.mjtGeom.mjGEOM_PLANE))
        zz = np.where(ok, np.stack([z - r, z + r]), 1.0)
        K, M = self.intr, CULL_MARGIN_PX
        u = K.cx + K.fx * np.stack([(x - r) / zz, (x + r) / zz]).reshape(4, -1)
        v = K.cy + K.fy * np.stack([(y - r) / zz, (y + r) / zz]).reshape(4, -1)
        rect = np.stack([u.min(0) - M, v.min(0) - M, u.max(0) + M, v.max(0) + M], axis=1)
        rect[~ok] = (-np.inf, -np.inf, np.inf, np.inf)
        return rect, np.stack([z - r, z + r], axis=1)

    def _label_counts(self, t_us: int, camera_pose, amodal: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tight boxes, visible pixels and unoccluded pixels of every object at `t_us` (state already set).

        Definitions (module docstring of `simbench.labels`): tight box and visible pixels from the segmentation of
        the full scene, unoccluded pixels from a render without scenery, or of the object alone when its amodal box
        overlaps another's. Exact shortcuts (same numbers as rendering everything, `tests/test_render.py`):
        an object whose bounding-sphere rectangle misses the image has no pixels (no render at all when none is in
        view); the full-scene render draws only the geoms that can reach some object's rectangle; the scenery-free
        render is needed only for objects whose rectangle some scenery geom reaches (or that a plane could hide),
        since elsewhere it shows the same pixels as the full render.
        """
        n = len(self._objs)
        r = self.renderer
        if not (self.label_shortcuts and hasattr(r, "segmentation_stats")):  # reference: full maps
            tight, vis = L.tight_boxes(self.geom_to_obj[r.segmentation(self.data)], n)
            _, alone = L.tight_boxes(self.geom_to_obj[r.segmentation(self.data, hide_static=True)], n)
            iso = lambda i: int(np.count_nonzero(self.geom_to_obj[r.segmentation(self._scratch, hide_static=True)]  # noqa: E731
                                                 == i))
        else:
            m = self.model
            rect, depth = self._geom_rects(self.data)
            W, H = self.width, self.height
            g_img = (rect[:, 0] < W) & (rect[:, 2] > 0) & (rect[:, 1] < H) & (rect[:, 3] > 0)
            obj_rect = np.zeros((n, 4))
            obj_far = np.zeros(n)
            obj_near = np.zeros(n)
            in_img = np.zeros(n, bool)
            for i, o in enumerate(self._objs):
                gi = o.geoms[g_img[o.geoms]]
                if gi.size:
                    in_img[i] = True
                    rr = rect[gi]
                    obj_rect[i] = (max(rr[:, 0].min(), 0.0), max(rr[:, 1].min(), 0.0), min(rr[:, 2].max(), W),
                                   min(rr[:, 3].max(), H))
                    obj_far[i] = depth[gi, 1].max()
                    obj_near[i] = depth[gi, 0].min()
            tight = np.full((n, 4), np.nan)
            vis = np.zeros(n, np.int64)
            alone = np.zeros(n, np.int64)
            if in_img.any():
                is_obj = self.geom_to_obj[:m.ngeom] >= 0
                plane = m.geom_type == int(mujoco.mjtGeom.mjGEOM_PLANE)
                oi = obj_rect[in_img]
                # geom g can take pixels of object i only where its rectangle meets i's and some of it is nearer
                # than i's farthest point (margin: depth-buffer resolution)
                reach = ((rect[:, None, 0] < oi[None, :, 2]) & (rect[:, None, 2] > oi[None, :, 0]) &
                         (rect[:, None, 1] < oi[None, :, 3]) & (rect[:, None, 3] > oi[None, :, 1]) &
                         (depth[:, None, 0] < obj_far[None, in_img] * (1 + 1e-3) + 1e-3))  # (ngeom, k)
                plane_hides = in_img & self._plane_may_hide()
                # a plane that can hide no object in view changes no object pixel: left out like far scenery
                keep = np.where(is_obj, g_img, np.where(plane, bool(plane_hides.any()), reach.any(axis=1)))
                tight, vis = r.segmentation_stats(self.data, self.geom_to_obj, n, keep=keep)
                scen = ~is_obj & ~plane
                need = np.zeros(n, bool)
                need[in_img] = (reach & scen[:, None]).any(axis=0)
                need |= plane_hides
                alone = vis.copy()
                if need.any():  # draw the objects that need it and those that could take pixels from them
                    ov = self._objects_overlap(obj_rect, obj_near, obj_far, in_img)
                    sel = need | ov[need].any(axis=0)
                    keep_b = np.zeros(m.ngeom, bool)
                    for i in np.flatnonzero(sel):
                        keep_b[self._objs[i].geoms] = True
                    _, bare = r.segmentation_stats(self.data, self.geom_to_obj, n, hide_static=True,
                                                   keep=keep_b & g_img)
                    alone[need] = bare[need]

            # another object can take pixels of i only if their rectangles meet and it is partly nearer: else i's
            # pixels rendered alone are those of the scenery-free render (`alone` so far)
            occluded = self._objects_overlap(obj_rect, obj_near, obj_far, in_img).any(axis=1)
            unoccluded = alone.copy()

            def iso(i: int) -> int:
                if not in_img[i]:
                    return 0
                if not occluded[i]:
                    return int(unoccluded[i])
                keep = np.zeros(m.ngeom, bool)
                keep[self._objs[i].geoms] = g_img[self._objs[i].geoms]
                return int(r.segmentation_stats(self._scratch, self.geom_to_obj, n, hide_static=True, keep=keep)[1][i])
        # objects whose amodal boxes overlap another's: count their unoccluded pixels rendered alone
        boxes = np.array([a[0] for a in amodal]).reshape(n, 4)
        for i in range(n):
            bi = boxes[i]
            if not np.all(np.isfinite(bi)):
                continue
            for j in range(n):
                bj = boxes[j]
                if j != i and np.all(np.isfinite(bj)) and bi[0] < bj[0] + bj[2] and bj[0] < bi[0] + bi[2] \
                        and bi[1] < bj[1] + bj[3] and bj[1] < bi[1] + bi[3]:
                    self._set_state(self._scratch, t_us, camera_pose, hide=set(range(n)) - {i}, set_rgba=False)
                    alone[i] = iso(i)
                    break
        return tight, vis, alone

    @staticmethod
    def _objects_overlap(rect: np.ndarray, near: np.ndarray, far: np.ndarray, in_img: np.ndarray) -> np.ndarray:
        """(n, n) bool: [i, j] = object j could take pixels of object i (rectangles meet, j partly nearer than i's
        farthest point, with a depth-buffer margin; both in view)."""
        ov = ((rect[:, None, 0] < rect[None, :, 2]) & (rect[:, None, 2] > rect[None, :, 0]) &
              (rect[:, None, 1] < rect[None, :, 3]) & (rect[:, None, 3] > rect[None, :, 1]) &
              (near[None, :] < far[:, None] * (1 + 1e-3) + 1e-3) & in_img[:, None] & in_img[None, :])
        np.fill_diagonal(ov, False)
        return ov

    def _plane_may_hide(self) -> np.ndarray:
        """(n_objects,) bool: some plane geom could hide part of the object (the camera or one of the object's
        bounding spheres is not strictly on the plane's front side)."""
        m, d = self.model, self.data
        out = np.zeros(len(self._objs), bool)
        for p in np.flatnonzero(m.geom_type == int(mujoco.mjtGeom.mjGEOM_PLANE)):
            nrm = d.geom_xmat[p].reshape(3, 3)[:, 2]
            p0 = d.geom_xpos[p]
            cam_ok = float((d.cam_xpos[self._cam_id] - p0) @ nrm) > 0
            for i, o in enumerate(self._objs):
                lo = ((d.geom_xpos[o.geoms] - p0) @ nrm - m.geom_rbound[o.geoms]).min() if o.geoms.size else 1.0
                out[i] |= not (cam_ok and lo > 0)
        return out

    def _label_all(self, t_us: int, camera_pose=None, details: bool = True) -> list[dict]:
        t_us = self._check_t(t_us)
        n = len(self._objs)
        self._set_state(self.data, t_us, camera_pose)
        amodal = [self._amodal(self.data, i) for i in range(n)]
        tight, vis, alone = self._label_counts(t_us, camera_pose, amodal)
        R, c = self._cam(self.data)
        out = []
        t = t_us * 1e-6
        for i, o in enumerate(self._objs):
            vf = float(vis[i] / alone[i]) if alone[i] > 0 else 0.0
            vf = min(vf, 1.0)
            tr = L.truncation(amodal[i][0], self.width, self.height)
            kept, reason = L.keep_box(tight[i], int(vis[i]), vf, tr, self.cfg.labels)
            d = {"track_id": o.spec.track_id, "class_id": CLASS_IDS[o.spec.cls], "class_name": o.spec.cls,
                 "archetype": o.spec.archetype, "t_us": t_us, "box": _box_or_none(tight[i]),
                 "amodal_box": _box_or_none(amodal[i][0]), "visible_px": int(vis[i]),
                 "unoccluded_px": int(alone[i]), "visible_fraction": vf, "truncation": tr, "kept": kept,
                 "reason": reason}
            if details:
                pos, vel, _, _ = o.traj.state(self.speed * t)
                vel_world = self.speed * vel[0]
                p_cam = R @ (pos[0] - c)
                # camera-frame velocity by a central difference of the camera-frame position (±50 µs)
                p_cam_v = self._cam_frame_velocity(i, t_us, camera_pose)
                d.update({"position_cam_m": p_cam.tolist(), "velocity_cam_mps": p_cam_v.tolist(),
                          "position_world_m": pos[0].tolist(), "velocity_world_mps": vel_world.tolist(),
                          "depth_m": float(p_cam[2])})
            out.append(d)
        return out

    def _cam_frame_velocity(self, i: int, t_us: int, camera_pose) -> np.ndarray:
        """Velocity (m/s) of object i in the camera frame: central difference (±50 µs) of its camera-frame position
        (includes the camera's own translation and rotation; a `camera_pose` override is held fixed)."""
        o = self._objs[i]
        h = 50
        ta, tb = max(t_us - h, 0), t_us + h
        pos, _, _, _ = o.traj.state(self.speed * np.array([ta, tb]) * 1e-6)
        if camera_pose is None:
            R, c = self._camera_at(np.array([ta, tb]))
        else:
            R0, c0 = self._cam(self.data)
            R, c = np.stack([R0, R0]), np.stack([c0, c0])
        p = np.einsum("tij,tj->ti", R, pos - c)
        return (p[1] - p[0]) / ((tb - ta) * 1e-6)

    def labels(self, t_us: int, camera_pose=None) -> np.ndarray:
        """`BBOX_DTYPE` boxes at `t_us` (tight segmentation boxes passing the drop rules), by track id."""
        rows = [(np.array(d["box"], np.float64), d["class_id"], d["track_id"])
                for d in self._label_all(t_us, camera_pose, details=False) if d["kept"]]
        return L.boxes_array(int(t_us), rows)

    def label_details(self, t_us: int, camera_pose=None) -> list[dict]:
        """Per-object diagnostics at `t_us`: tight and amodal box, visible fraction, truncation, kept/reason,
        3D position (m) and velocity (m/s) in the OpenCV camera frame (x right, y down, z forward) and world."""
        return self._label_all(t_us, camera_pose)

    def all_labels(self) -> np.ndarray:
        """Labels at every `label_times()` entry, concatenated (sorted by t)."""
        parts = [self.labels(int(t)) for t in self.label_times()]
        return np.concatenate(parts) if parts else L.boxes_array(0, [])

    # ------------------------------------------------------------------------------------------------ sampling
    def _build_keypoint_model(self) -> None:
        """Per object: rigid-geom bbox corners in the body frame, and per bird wing its hinge and wing-frame corners,
        so key points at many times are computed in closed form (no MuJoCo state) by `_keypoints_at`."""
        m = self.model
        for o in self._objs:
            root, wings = [], {}
            for g, c in zip(o.rigid, o.corners):
                gm = np.zeros(9)
                mujoco.mju_quat2Mat(gm, m.geom_quat[g])
                pts = c @ gm.reshape(3, 3).T + m.geom_pos[g]
                b = int(m.geom_bodyid[g])
                if b == o.body_id:
                    root.append(pts)
                else:  # a wing body (child of the object body, identity orientation, one hinge)
                    wings.setdefault(b, []).append(pts)
            o.kp_root = np.concatenate(root) if root else np.zeros((0, 3))
            o.kp_wings = []
            for b, parts in sorted(wings.items()):
                j = int(m.body_jntadr[b])
                o.kp_wings.append((m.body_pos[b].copy(), m.jnt_axis[j].copy(), np.concatenate(parts)))

    def _keypoints_at(self, t_us: np.ndarray) -> np.ndarray:
        """World key points (T, P, 3) of all objects at times `t_us` (closed form, vectorised)."""
        to = self.speed * np.asarray(t_us, np.float64) * 1e-6
        out = []
        for o in self._objs:
            pos, _, _, R = o.traj.state(to, as_matrix=True)
            Rt = R.transpose(0, 2, 1)
            out.append(pos[:, None] + o.kp_root @ Rt)
            if o.kp_wings:
                ang = o.flap.angle(to)
                for off, axis, pts in o.kp_wings:
                    Rw = axis_angle_mat(axis, ang)
                    local = off + pts @ Rw.transpose(0, 2, 1)
                    out.append(pos[:, None] + local @ Rt)
        if not out:
            return np.zeros((len(to), 0, 3))
        return np.concatenate(out, axis=1)

    def _keypoints_cam(self, t_us: np.ndarray, Rc: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Key points (T, P, 3) in the OpenCV frame of the fixed camera (Rc (3, 3), c (3,)): `_keypoints_at`
        mapped by p_cv = Rc (p - c), composed per object as one (T, 3, 3) rotation and offset, then 3 matrix
        products per point set (same points up to floating-point rounding)."""
        to = self.speed * np.asarray(t_us, np.float64) * 1e-6
        out = []

        def put(M: np.ndarray, b: np.ndarray, pts: np.ndarray) -> None:
            o = np.empty((len(to), len(pts), 3))
            for i in range(3):
                np.add(M[:, i, :] @ pts.T, b[:, i, None], out=o[..., i])
            out.append(o)

        for o in self._objs:
            pos, _, _, R = o.traj.state(to, as_matrix=True)
            M = Rc @ R                                   # body -> camera
            b = (pos - c) @ Rc.T
            put(M, b, o.kp_root)
            if o.kp_wings:
                ang = o.flap.angle(to)
                for off, axis, pts in o.kp_wings:
                    put(M @ axis_angle_mat(axis, ang), b + off @ M.transpose(0, 2, 1), pts)
        if not out:
            return np.zeros((len(to), 0, 3))
        return np.concatenate(out, axis=1)

    def _camera_at(self, t_us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rig cameras at times `t_us`: (R (T, 3, 3), c (T, 3)) with p_cv = R @ (p - c)."""
        pos, rot = self.rig.pose(np.asarray(t_us, np.float64) * 1e-6)
        return _RIG_TO_CV @ rot.as_matrix().transpose(0, 2, 1), pos

    def _project_many(self, R: np.ndarray, c: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """(T, P, 2) px of world points `pts` (T, P, 3) or (P, 3); NaN where behind the camera."""
        if pts.ndim == 2:
            pts = np.broadcast_to(pts, (len(R),) + pts.shape)
        return self.intr.project((pts - c[:, None]) @ R.transpose(0, 2, 1))[0]

    def _background_points(self, R: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Scenery points hit by a 12x9 grid of camera rays (static geoms only) and directions of sky rays."""
        us = np.linspace(0.5, self.width - 0.5, 12)
        vs = np.linspace(0.5, self.height - 0.5, 9)
        uu, vv = (a.ravel() for a in np.meshgrid(us, vs))
        rays = np.stack([(uu - self.intr.cx) / self.intr.fx, (vv - self.intr.cy) / self.intr.fy,
                         np.ones(uu.size)], axis=1) @ R  # camera -> world (R^T on row vectors)
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        group = np.zeros(6, np.uint8)
        group[A.STATIC_GROUP] = 1
        n = len(rays)
        gid = np.zeros(n, np.int32)
        dist = np.zeros(n, np.float64)
        mujoco.mj_multiRay(self.model, self._static_data, c, rays.ravel().copy(), group, 1, -1, gid, dist, None, n,
                           1e4)
        hit = dist >= 0
        uv = np.stack([uu, vv], axis=1)
        return c + rays[hit] * dist[hit, None], rays[~hit], np.concatenate([uv[hit], uv[~hit]])

    def _max_disp(self, t0: int, cand: np.ndarray, moving_cam: bool) -> np.ndarray:
        """Max image displacement (px) of any key point between t0 and each candidate time (vector)."""
        times = np.concatenate([[t0], cand])
        R, c = self._camera_at(times)
        disp = np.zeros(len(cand))
        kp = self._keypoints_at(times)
        if kp.shape[1]:
            uv = self._project_many(R, c, kp)
            ok = np.isfinite(uv).all(axis=-1)
            m = 2.0
            inside = ok & (uv[..., 0] > -m) & (uv[..., 0] < self.width + m) & (uv[..., 1] > -m) \
                & (uv[..., 1] < self.height + m)
            d = np.linalg.norm(uv[1:] - uv[:1], axis=-1)
            valid = ok[1:] & ok[:1] & (inside[1:] | inside[:1])
            disp = np.max(np.where(valid, d, 0.0), axis=1)
        if moving_cam:
            pts, dirs, uv_ref = self._background_points(R[0], c[0])
            parts = []
            if len(pts):
                parts.append(self._project_many(R[1:], c[1:], pts))
            if len(dirs):
                parts.append(self._project_many(R[1:], np.zeros_like(c[1:]), dirs))
            d = np.linalg.norm(np.concatenate(parts, axis=1) - uv_ref[None], axis=-1)
            disp = np.maximum(disp, np.max(np.where(np.isfinite(d), d, 1e9), axis=1))
        return disp

    def sample_times(self, lambda_px: float = 1.0, min_hz: float = 30.0, max_hz: float = 10000.0,
                     flicker_steps: int = 8) -> Iterator[int]:
        """Adaptive render times (µs): strictly increasing, first 0, last `duration_us` (see module docstring).

        Each step is the largest dt in [1/max_hz, 1/min_hz] (and <= 1/(flicker_steps k f_flicker)) such that
        the key-point displacement stays <= `lambda_px` at dt and at every smaller time of a 24-point ladder
        (geometric from 1/max_hz, then refined linearly), checked from the exact closed-form state.
        """
        lam = _check_pos("lambda_px", lambda_px)
        min_hz = _check_pos("min_hz", min_hz)
        max_hz = _check_pos("max_hz", max_hz)
        if max_hz < min_hz:
            raise InputError(f"max_hz ({max_hz}) must be >= min_hz ({min_hz})")
        dt_max = max(1, int(1e6 / min_hz))
        dt_min = max(1, int(np.ceil(1e6 / max_hz)))
        fl = [o.spec.flicker_hz for o in self._objs if len(o.flicker)]
        if fl and flicker_steps > 0:
            dt_max = max(dt_min, min(dt_max, int(1e6 / (flicker_steps * self.speed * max(fl)))))
        moving_cam = self.cfg.camera.rig != "static"
        stats = {"n": 1, "forced_by_max_hz": 0, "lambda_px": lam, "min_hz": min_hz, "max_hz": max_hz,
                 "flicker_steps": flicker_steps, "dt_max_us": dt_max, "dt_min_us": dt_min,
                 "method": "ladder" if moving_cam or not self.grid_sampling else "grid"}
        self.sampling_stats = stats
        D = self.duration_us
        t = 0
        yield 0
        if stats["method"] == "grid":
            yield from self._grid_times(lam, dt_min, dt_max, stats)
            return
        while t < D:
            hi = min(dt_max, D - t)
            lo = min(dt_min, hi)
            ladder = np.unique(np.round(np.geomspace(lo, hi, 24)).astype(np.int64)) if hi > lo else np.array([hi])
            ok = self._max_disp(t, t + ladder, moving_cam) <= lam
            k = len(ladder) if ok.all() else int(np.argmin(ok))  # first failure
            if k == 0:
                dt = lo
                stats["forced_by_max_hz"] += int(lo == dt_min)  # bound not met even at 1/max_hz
            elif k == len(ladder):
                dt = int(ladder[-1])
            else:  # refine linearly between the last pass and the first failure
                a, b = int(ladder[k - 1]), int(ladder[k])
                fine = np.unique(np.linspace(a, b, 10).round().astype(np.int64))[1:-1]
                dt = a
                if len(fine):
                    okf = self._max_disp(t, t + fine, moving_cam) <= lam
                    j = len(fine) if okf.all() else int(np.argmin(okf))
                    if j:
                        dt = int(fine[j - 1])
            t = min(t + dt, D)
            stats["n"] += 1
            yield t

    def _grid_times(self, lam: float, g: int, dt_max: int, stats: dict) -> Iterator[int]:
        """Static rig: render times after 0 on the grid of multiples of `g` µs (1/max_hz; and the duration). Each
        step is the largest multiple of g up to `dt_max` such that no key point moves more than `lam` px between
        the step's start and ANY grid time inside it (every grid time is checked, so oscillations are caught at g
        resolution). Key-point positions come from one vectorised evaluation per window of `GRID_WINDOW` grid
        times (or more, to hold the longest step); each step looks at a block of candidates sized from the
        previous step and widens it only while all pass (the result does not depend on the block size)."""
        D = self.duration_us
        kmax = max(1, dt_max // g)
        n_win = max(GRID_WINDOW, kmax + 1)  # a step never leaves its window
        Rc, c0 = self._camera_at(np.array([0]))  # the static rig's camera
        W, H, m = self.width, self.height, 2.0
        win_t0, uv, ok, inside = 0, None, None, None
        lam2 = lam * lam
        t, prev_k = 0, 8
        while t < D:
            n_cand = min(kmax, -(-(D - t) // g))  # candidates t + j g (j = 1..n_cand), the last one clipped to D
            k, lo = None, 0
            block = min(n_cand, max(8, 2 * prev_k + 8))
            while k is None:
                hi = block
                if uv is None or (t - win_t0) // g + hi > n_win - 1:  # a new window from t
                    win_t0 = t
                    times = np.minimum(t + g * np.arange(n_win, dtype=np.int64), D)
                    kp = self._keypoints_cam(times, Rc[0], c0[0])
                    uv = self.intr.project(kp)[0] if kp.shape[1] else np.zeros((len(times), 0, 2))
                    u, v = np.ascontiguousarray(uv[..., 0]), np.ascontiguousarray(uv[..., 1])
                    ok = np.isfinite(u) & np.isfinite(v)
                    inside = ok & (u > -m) & (u < W + m) & (v > -m) & (v < H + m)
                i0 = (t - win_t0) // g
                sl = slice(i0 + 1 + lo, i0 + 1 + hi)
                du, dv = u[sl] - u[i0], v[sl] - v[i0]
                valid = ok[sl] & ok[i0] & (inside[sl] | inside[i0])
                bad = np.flatnonzero(np.any(valid & (du * du + dv * dv > lam2), axis=1))
                if bad.size:
                    k = lo + int(bad[0])  # candidates before the first failure pass
                elif hi >= n_cand:
                    k = n_cand
                else:
                    lo, block = hi, min(n_cand, 2 * hi)
            if k == 0:
                k = 1
                stats["forced_by_max_hz"] += 1
            prev_k = k
            t = min(t + k * g, D)
            stats["n"] += 1
            yield t

    # ------------------------------------------------------------------------------------------------ meta
    def object_states(self, t_us: int) -> list[dict]:
        """World-frame state of each object at `t_us`: position (m), velocity (m/s, real time), quaternion wxyz."""
        t = self._check_t(t_us) * 1e-6
        out = []
        for o in self._objs:
            pos, vel, acc, quat = o.traj.state(self.speed * t)
            out.append({"track_id": o.spec.track_id, "class_id": CLASS_IDS[o.spec.cls],
                        "position_m": pos[0].tolist(), "velocity_mps": (self.speed * vel[0]).tolist(),
                        "acceleration_mps2": (self.speed**2 * acc[0]).tolist(), "quat_wxyz": quat[0].tolist()})
        return out

    def camera_pose(self, t_us: int) -> tuple[np.ndarray, np.ndarray]:
        """Rig pose at `t_us`: world position (3,) and quaternion wxyz (4,) (rig frame x fwd, y left, z up)."""
        pos, rot = self.rig.pose(self._check_t(t_us) * 1e-6)
        return pos[0], rotation_wxyz(rot)

    @property
    def meta(self) -> dict:
        """JSON-serialisable description of the sequence (see CONTRACTS.md meta.json)."""
        objs = []
        for i, o in enumerate(self._objs):
            d = o.spec.to_meta()
            d.update(class_id=CLASS_IDS[o.spec.cls], object_index=i, trajectory=o.traj.describe())
            if o.flap is not None:
                d["flapping"] = o.flap.describe()
            objs.append(d)
        return {
            "generator": GENERATOR_VERSION, "scene": self.cfg.name, "scene_config": self.cfg.to_dict(),
            "seed": self.seed, "seeds": {"root": self._root_entropy, "streams": ["layout", "scenery", "camera",
                                                                               "motion"]},
            "speed": self.speed, "duration_us": self.duration_us, "label_hz": self.label_hz,
            "camera": {"intrinsics": self.intr.to_dict(), **self.rig.describe(),
                       "base_position_m": self.rig.base()[0].tolist(),
                       "base_quat_wxyz": rotation_wxyz(self.rig.base()[1]).tolist(),
                       "frame": "OpenCV camera frame for 3D labels: x right, y down, z forward"},
            "objects": objs, "light": self.light, "scenery_counts": self.scenery.counts,
            "render": {"width": self.width, "height": self.height, "shadows": self.settings.shadows,
                       "reflections": self.settings.reflections, "multisamples": self.settings.multisamples,
                       "luminance": "linear Rec.709 Y from sRGB-decoded RGB, float32 [0,1]",
                       "props": "semi-transparent discs, opacity flicker at flicker_hz*k (aliased blade pass)",
                       "mujoco": mujoco.__version__,
                       "gl_renderer": getattr(self.renderer, "gl_renderer", "unknown") if self.renderer else "unknown",
                       "ground_grid_m": A.GROUND_GRID_M, "builtin_slices_stacks": [A.NUM_SLICES, A.NUM_STACKS]},
            "label_rules": self.cfg.to_dict()["labels"],
        }

    def close(self) -> None:
        """Release the GL contexts."""
        r = getattr(self, "renderer", None)
        if r is not None:
            r.close()
            self.renderer = None

    def __enter__(self) -> "SequenceSource":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def _check_camera_pose(camera_pose) -> tuple[np.ndarray, np.ndarray]:
    """Validate a (position (3,) m, quaternion wxyz (4,)) camera override; returns float arrays (unit quaternion)."""
    try:
        pos, q = (np.asarray(v, np.float64) for v in camera_pose)
    except (TypeError, ValueError):
        raise InputError("camera_pose: expected (position (3,), quaternion wxyz (4,))") from None
    if pos.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(pos)) and np.all(np.isfinite(q))):
        raise InputError(f"camera_pose: expected finite position (3,) and quaternion (4,), got shapes "
                         f"{pos.shape} and {q.shape}")
    n = np.linalg.norm(q)
    if n < 1e-9:
        raise InputError("camera_pose: zero quaternion")
    return pos, q / n


def _merge_boxes(box: np.ndarray, slack_px: float = 0.0) -> np.ndarray:
    """Integer pixel boxes (u0, v0, u1, v1): merge two while they overlap or their bounding box is at most
    `slack_px` px larger than the two together, until no pair qualifies (fewer, larger boxes)."""
    boxes = [b for b in box.tolist() if b[2] > b[0] and b[3] > b[1]]

    def area(b) -> int:
        return (b[2] - b[0]) * (b[3] - b[1])

    merged = True
    while merged and len(boxes) > 1:
        merged = False
        out: list = []
        for b in boxes:
            for o in out:
                u = (min(o[0], b[0]), min(o[1], b[1]), max(o[2], b[2]), max(o[3], b[3]))
                if (b[0] < o[2] and o[0] < b[2] and b[1] < o[3] and o[1] < b[3]) or \
                        area(u) <= area(b) + area(o) + slack_px:
                    o[0], o[1], o[2], o[3] = u
                    merged = True
                    break
            else:
                out.append(list(b))
        boxes = out
    return np.array(boxes, np.int64).reshape(-1, 4)


def _box_or_none(b: np.ndarray) -> list[float] | None:
    """[x, y, w, h] floats, or None when the box does not exist (object not visible / behind the camera)."""
    return [float(v) for v in b] if np.all(np.isfinite(b)) else None


def rotation_wxyz(rot) -> np.ndarray:
    """Quaternion wxyz (4,) of a single scipy Rotation (possibly of length 1)."""
    q = np.atleast_2d(rot.as_quat())[0]
    return np.array([q[3], q[0], q[1], q[2]])
