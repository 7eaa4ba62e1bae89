"""Scene configuration: dataclasses, YAML loading and validation.

A scene is one YAML file in the scenes folder — ``$SIMBENCH_SCENES_DIR`` when set, else the built-in ones
(``scenes/`` of a checkout, package data of an installed wheel: `simbench.resources.scenes_dir`); the file's stem
is the scene name, so a user adds a scene by adding a file. Every field has a default, so a scene file
only lists what differs. Unknown fields and bad values raise `InputError` with a one-line message naming the field
and the value, e.g. ``scene 'x' (scenes/x.yaml): field 'camera.rig' has invalid value 'spin' (expected one of ...)``.

Units: metres, degrees, seconds/Hz in configs (the renderer converts to µs internally).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from chronofuse.classes import SYNTHETIC_CLASS_IDS as CLASS_IDS
from chronofuse.errors import InputError

#: archetypes per class (procedural builders in `simbench.assets`)
ARCHETYPES: dict[str, tuple[str, ...]] = {
    "drone": ("whoop", "tello", "camera"),
    "bird": ("songbird", "pigeon", "corvid", "gull"),
    "insect": ("fly", "bee", "moth"),
}
RIGS = ("static", "pan_tilt", "handheld", "moving")
LIGHTS = ("day", "overcast", "dusk", "random")
GROUNDS = ("grass", "dirt", "none")

Range = tuple[float, float]


@dataclass(frozen=True)
class ObjectGroup:
    """A group of flying objects of one class.

    Attributes:
        cls: "drone" | "bird" | "insect".
        count: number of objects, an int or a [min, max] range (uniform integer, inclusive).
        archetypes: subset of `ARCHETYPES[cls]` to draw from (empty = all).
        apparent_size_deg: [min, max] angular size (deg) of the object's nominal size at its typical depth; sets
            the depth at which it flies independently of resolution.
        speed_scale: multiplies the class's nominal speeds (1 = nominal; drones 2-8 m/s dash, birds 5-14 m/s,
            insects 0.5-3 m/s).
        in_view_fraction: fraction of waypoints placed inside the camera's field of view (rest up to 40 % outside,
            so objects enter and leave the frame).
    """

    cls: str = "drone"
    count: tuple[int, int] = (1, 1)
    archetypes: tuple[str, ...] = ()
    apparent_size_deg: Range = (1.5, 8.0)
    speed_scale: float = 1.0
    in_view_fraction: float = 0.8


@dataclass(frozen=True)
class CameraConfig:
    """Camera rig (its motion is NOT affected by the speed multiplier).

    Attributes:
        rig: "static" | "pan_tilt" (slow sinusoidal pan/tilt) | "handheld" (small multi-frequency jitter) |
            "moving" (platform translating back and forth plus slow yaw).
        hfov_deg: horizontal field of view (deg); fy = fx (square pixels), vertical fov follows from the aspect.
        height_m: camera height above the ground (m).
        pitch_deg: camera pitch (deg, positive = looking up).
        pan_deg, tilt_deg, pan_hz: pan/tilt amplitudes (deg) and pan frequency (Hz; tilt runs at 0.7x).
        jitter_deg, jitter_m: hand-held rotation (deg) and translation (m) jitter amplitudes.
        platform_speed_mps, platform_range_m: moving-platform peak speed (m/s) and travel range (m) along the
            view axis (the platform dollies between -range and 0 m and sways sideways by ±15 % of the range).
    """

    rig: str = "static"
    hfov_deg: float = 70.0
    height_m: float = 1.6
    pitch_deg: float = 8.0
    pan_deg: float = 15.0
    tilt_deg: float = 4.0
    pan_hz: float = 0.05
    jitter_deg: float = 0.25
    jitter_m: float = 0.004
    platform_speed_mps: float = 1.5
    platform_range_m: float = 6.0


@dataclass(frozen=True)
class BackgroundConfig:
    """Static scenery (procedural; see `simbench.assets`). Counts are ints or [min, max] ranges."""

    ground: str = "grass"
    clouds: tuple[int, int] = (6, 12)
    vegetation: tuple[int, int] = (10, 20)
    trees: tuple[int, int] = (2, 5)
    buildings: tuple[int, int] = (0, 0)
    occluders: tuple[int, int] = (0, 0)


@dataclass(frozen=True)
class LabelRules:
    """Rules for keeping a box (documented in README):

    kept iff visible tight box w >= `min_side_px` and h >= `min_side_px`, visible fraction (visible pixels /
    pixels the object would cover in the image without occluders) >= `min_visible_fraction`, and truncation
    (fraction of the amodal box outside the image) <= `max_truncation`.
    """

    min_side_px: float = 2.0
    min_visible_fraction: float = 0.2
    max_truncation: float = 0.75


@dataclass(frozen=True)
class SceneConfig:
    """A complete scene description (see module docstring)."""

    name: str = "custom"
    description: str = ""
    objects: tuple[ObjectGroup, ...] = (ObjectGroup(),)
    camera: CameraConfig = CameraConfig()
    background: BackgroundConfig = BackgroundConfig()
    light: str = "day"
    labels: LabelRules = LabelRules()

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict of all fields."""
        return _to_plain(dataclasses.asdict(self))


def _to_plain(o: Any) -> Any:
    if isinstance(o, dict):
        return {k: _to_plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_to_plain(v) for v in o]
    return o


# --------------------------------------------------------------------------------------------------------- loading

def scenes_dir() -> Path:
    """Folder of scene files: ``$SIMBENCH_SCENES_DIR``, or the built-in scenes (`simbench.resources.scenes_dir`)."""
    from simbench.resources import scenes_dir as shipped

    env = os.environ.get("SIMBENCH_SCENES_DIR")
    return Path(env) if env else shipped()


def list_scenes() -> list[str]:
    """Names of the available scene files (sorted)."""
    d = scenes_dir()
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


def load_scene(scene: str | os.PathLike | SceneConfig) -> SceneConfig:
    """Return a validated `SceneConfig` from a config, a built-in scene name or a path to a YAML file."""
    if isinstance(scene, SceneConfig):
        return validate_scene(scene, where=f"scene {scene.name!r}")
    p = Path(scene)
    if isinstance(scene, str) and not scene.endswith((".yaml", ".yml")) and os.sep not in scene:
        p = scenes_dir() / f"{scene}.yaml"
        if not p.is_file():
            raise InputError(f"unknown scene {scene!r} (available: {', '.join(list_scenes()) or 'none'})")
    if not p.is_file():
        raise InputError(f"scene file not found: {p}")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        line = str(exc).replace("\n", " ")
        raise InputError(f"scene file {p}: invalid YAML ({line})") from None
    if not isinstance(data, dict):
        raise InputError(f"scene file {p}: expected a mapping at top level, got {type(data).__name__}")
    data.setdefault("name", p.stem)
    return scene_from_dict(data, where=f"scene {p.stem!r} ({p})")


def scene_from_dict(data: dict[str, Any], where: str = "scene") -> SceneConfig:
    """Build and validate a `SceneConfig` from a plain dict (as read from YAML)."""
    cfg = _build(SceneConfig, data, "", where)
    return validate_scene(cfg, where)


def _fail(where: str, path: str, value: Any, expected: str) -> InputError:
    return InputError(f"{where}: field {path!r} has invalid value {value!r} (expected {expected})")


def _build(cls: type, data: Any, prefix: str, where: str) -> Any:
    if not isinstance(data, dict):
        raise _fail(where, prefix.rstrip(".") or "<top>", data, "a mapping")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, val in data.items():
        path = f"{prefix}{key}"
        if key not in fields:
            raise InputError(f"{where}: unknown field {path!r} (value {val!r}; known: {', '.join(fields)})")
        default = getattr(cls(), key)
        kwargs[key] = _convert(default, val, path, where)
    return cls(**kwargs)


def _convert_range(default: tuple, val: Any, path: str, where: str) -> tuple:
    """A [min, max] range (or one number for both) of the kind of `default`'s (int or float), 0 <= min <= max."""
    is_int = all(isinstance(x, int) for x in default)
    kind = int if is_int else float
    vals = val if isinstance(val, list) else [val, val]
    if (len(vals) != 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in vals)
            or (is_int and not all(float(x).is_integer() for x in vals))):
        raise _fail(where, path, val, f"a {'integer' if is_int else 'number'} or [min, max]")
    lo, hi = kind(vals[0]), kind(vals[1])
    if lo > hi or lo < 0:
        raise _fail(where, path, val, "0 <= min <= max")
    return (lo, hi)


def _convert(default: Any, val: Any, path: str, where: str) -> Any:
    """`val` (from YAML) checked and converted to the type of the field's `default` (`InputError` naming `path`)."""
    if dataclasses.is_dataclass(default):
        return _build(type(default), val, path + ".", where)
    if isinstance(default, tuple) and default and dataclasses.is_dataclass(default[0]):
        if not isinstance(val, list) or not val:
            raise _fail(where, path, val, "a non-empty list")
        return tuple(_build(type(default[0]), v, f"{path}[{i}].", where) for i, v in enumerate(val))
    if isinstance(default, tuple) and len(default) == 2 and all(isinstance(x, (int, float)) for x in default):
        return _convert_range(default, val, path, where)
    if isinstance(default, tuple):  # tuple of strings
        if isinstance(val, str):
            val = [val]
        if not isinstance(val, list) or not all(isinstance(x, str) for x in val):
            raise _fail(where, path, val, "a list of names")
        return tuple(val)
    if isinstance(default, bool):
        if not isinstance(val, bool):
            raise _fail(where, path, val, "true or false")
        return val
    if isinstance(default, (int, float)):
        if isinstance(val, bool) or not isinstance(val, (int, float)) or val != val:
            raise _fail(where, path, val, "a number")
        return type(default)(val) if isinstance(default, float) else val
    if isinstance(default, str):
        if not isinstance(val, str):
            raise _fail(where, path, val, "a string")
        return val
    raise _fail(where, path, val, type(default).__name__)  # pragma: no cover


def _check(ok: bool, where: str, path: str, value: Any, expected: str) -> None:
    if not ok:
        raise _fail(where, path, value, expected)


def validate_scene(cfg: SceneConfig, where: str = "scene") -> SceneConfig:
    """Check value ranges and names; raise `InputError` naming the first bad field."""
    for i, g in enumerate(cfg.objects):
        p = f"objects[{i}]."
        _check(g.cls in CLASS_IDS, where, p + "cls", g.cls, "one of " + ", ".join(CLASS_IDS))
        for a in g.archetypes:
            _check(a in ARCHETYPES[g.cls], where, p + "archetypes", a, "one of " + ", ".join(ARCHETYPES[g.cls]))
        _check(g.count[1] <= 64, where, p + "count", list(g.count), "at most 64 objects")
        _check(0.05 <= g.apparent_size_deg[0] and g.apparent_size_deg[1] <= 60, where, p + "apparent_size_deg",
               list(g.apparent_size_deg), "a range within [0.05, 60] deg")
        _check(0 < g.speed_scale <= 20, where, p + "speed_scale", g.speed_scale, "a number in (0, 20]")
        _check(0 <= g.in_view_fraction <= 1, where, p + "in_view_fraction", g.in_view_fraction, "a number in [0, 1]")
    c = cfg.camera
    _check(c.rig in RIGS, where, "camera.rig", c.rig, "one of " + ", ".join(RIGS))
    _check(5 <= c.hfov_deg <= 150, where, "camera.hfov_deg", c.hfov_deg, "a number in [5, 150]")
    _check(0.05 <= c.height_m <= 200, where, "camera.height_m", c.height_m, "a number in [0.05, 200]")
    _check(-60 <= c.pitch_deg <= 80, where, "camera.pitch_deg", c.pitch_deg, "a number in [-60, 80]")
    for name in ("pan_deg", "tilt_deg", "pan_hz", "jitter_deg", "jitter_m", "platform_speed_mps",
                 "platform_range_m"):
        v = getattr(c, name)
        _check(0 <= v <= 1000, where, f"camera.{name}", v, "a non-negative number")
    b = cfg.background
    _check(b.ground in GROUNDS, where, "background.ground", b.ground, "one of " + ", ".join(GROUNDS))
    for name in ("clouds", "vegetation", "trees", "buildings", "occluders"):
        v = getattr(b, name)
        _check(v[1] <= 200, where, f"background.{name}", list(v), "at most 200")
    _check(cfg.light in LIGHTS, where, "light", cfg.light, "one of " + ", ".join(LIGHTS))
    r = cfg.labels
    _check(r.min_side_px >= 0, where, "labels.min_side_px", r.min_side_px, "a non-negative number")
    _check(0 <= r.min_visible_fraction <= 1, where, "labels.min_visible_fraction", r.min_visible_fraction,
           "a number in [0, 1]")
    _check(0 <= r.max_truncation <= 1, where, "labels.max_truncation", r.max_truncation, "a number in [0, 1]")
    return cfg
