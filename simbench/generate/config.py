"""`GenerateConfig`: everything that determines the *content* of a generated dataset, validated.

Execution settings (output folder, worker count, Ray address) are not part of the config: they never change a byte
of ``events.h5`` or ``labels.npy``. The config's canonical JSON is stored in ``dataset.json``; rerunning into the same
folder requires the same config (otherwise `InputError`, nothing is touched).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from chronofuse.errors import InputError

#: DVS presets of `simbench.events.DVSConfig`
DVS_PRESETS = ("clean", "noisy", "realistic")
#: split names, in the order of ``--splits``
SPLIT_NAMES = ("train", "val", "test")
#: RGB frame rate of the optional ``frames.h5`` (Hz), like FRED's synchronized RGB
FRAMES_HZ = 30.0
#: `GenerateConfig.lambda_scaling` values
LAMBDA_SCALINGS = ("speed", "fixed")


def format_speed(k: float) -> str:
    """Speed as printed in folder names: 1 -> '1', 2.0 -> '2', 1.5 -> '1.5' (shortest exact decimal)."""
    return np.format_float_positional(float(k), trim="-")


def speed_dirname(k: float) -> str:
    """``speed_<k>x`` folder name (CONTRACTS.md "Dataset layout")."""
    return f"speed_{format_speed(k)}x"


def parse_resolution(text: str) -> tuple[int, int]:
    """'320x240' -> (width, height) in px; raises `InputError` unless it is ``WxH`` with positive integers."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not m:
        raise InputError(f"resolution must be WxH (e.g. 320x240), got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (8 <= w <= 65535 and 8 <= h <= 65535):
        raise InputError(f"resolution {w}x{h} out of range (each side 8..65535 px)")
    return w, h


@dataclass(frozen=True)
class GenerateConfig:
    """What to generate. Units: durations in µs, rates in Hz, sizes in px.

    Attributes:
        scene: scene name (`simbench.scenes.load_scene`), e.g. "mixed".
        speeds: speed multipliers k > 0 (object motion k× faster; same scene at every k).
        sequences: number of sequences (scenes) per speed.
        duration_us: length of every sequence (µs).
        splits: fractions for (train, val, test), summing to 1.
        width, height: sensor size (px).
        seed: dataset seed; per-sequence seeds derive from (seed, sequence index).
        dvs: DVS preset name ("clean", "noisy", "realistic").
        frames: also write ``frames.h5`` (RGB at `frames_hz`).
        label_hz: label rate (Hz).
        lambda_px: adaptive sampling target: max image motion between renders (px) at speed 1.
        lambda_scaling: how the target scales with the speed k: "speed" (λ(k) = min(lambda_px · k,
            lambda_max_px): the event-timing error of a given λ shrinks ∝ λ / k, `results/sampling/`) or "fixed"
            (lambda_px at every speed).
        lambda_max_px: cap of the speed-scaled target (px).
        frames_hz: RGB frame rate of ``frames.h5`` (Hz).
    """

    scene: str = "mixed"
    speeds: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0)
    sequences: int = 32
    duration_us: int = 10_000_000
    splits: tuple[float, float, float] = (0.7, 0.15, 0.15)
    width: int = 320
    height: int = 240
    seed: int = 0
    dvs: str = "realistic"
    frames: bool = False
    label_hz: float = 60.0
    lambda_px: float = 1.0
    lambda_scaling: str = "speed"
    lambda_max_px: float = 4.0
    frames_hz: float = FRAMES_HZ
    version: int = field(default=1)  # layout/config schema version

    def validate(self) -> "GenerateConfig":
        """Check every field; raise `InputError` naming the first problem. Returns self."""
        if not isinstance(self.scene, str) or not self.scene:
            raise InputError("scene name must be a non-empty string")
        self._check_speeds()
        if int(self.sequences) < 1:
            raise InputError(f"--sequences must be >= 1, got {self.sequences}")
        if int(self.duration_us) < 1000:
            raise InputError(f"duration must be >= 1 ms, got {self.duration_us} µs")
        self._check_splits()
        if not (8 <= int(self.width) <= 65535 and 8 <= int(self.height) <= 65535):
            raise InputError(f"resolution {self.width}x{self.height} out of range (each side 8..65535 px)")
        if int(self.seed) < 0:
            raise InputError(f"--seed must be >= 0, got {self.seed}")
        if self.dvs not in DVS_PRESETS:
            raise InputError(f"unknown DVS preset {self.dvs!r} (known: {', '.join(DVS_PRESETS)})")
        if self.lambda_scaling not in LAMBDA_SCALINGS:
            raise InputError(f"unknown lambda scaling {self.lambda_scaling!r} (known: {', '.join(LAMBDA_SCALINGS)})")
        for name, v in (("label_hz", self.label_hz), ("lambda_px", self.lambda_px), ("frames_hz", self.frames_hz),
                        ("lambda_max_px", self.lambda_max_px)):
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be > 0, got {v}")
        return self

    def _check_speeds(self) -> None:
        """At least one speed, each finite and > 0, no two with the same folder name."""
        if len(self.speeds) == 0:
            raise InputError("need at least one speed")
        for k in self.speeds:
            if not (math.isfinite(k) and k > 0):
                raise InputError(f"speed must be > 0, got {k}")
        names = [format_speed(k) for k in self.speeds]
        if len(set(names)) != len(names):
            raise InputError(f"duplicate speeds {names}")

    def _check_splits(self) -> None:
        """Three fractions (train, val, test), each finite and >= 0, summing to 1."""
        if len(self.splits) != 3:
            raise InputError(f"--splits needs 3 fractions (train val test), got {len(self.splits)}")
        if any(not math.isfinite(s) or s < 0 for s in self.splits):
            raise InputError(f"split fractions must be >= 0, got {list(self.splits)}")
        if abs(sum(self.splits) - 1.0) > 1e-6:
            raise InputError(f"split fractions must sum to 1, got {list(self.splits)} (sum {sum(self.splits):g})")

    def lambda_at(self, speed: float) -> float:
        """The adaptive-sampling target λ (px) of the sequences at speed `speed` (see `lambda_scaling`)."""
        if self.lambda_scaling == "fixed":
            return float(self.lambda_px)
        return float(min(self.lambda_px * float(speed), max(self.lambda_max_px, self.lambda_px)))

    @property
    def speed_names(self) -> list[str]:
        """``speed_<k>x`` folder names, in the order of `speeds`."""
        return [speed_dirname(k) for k in self.speeds]

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict (lists instead of tuples)."""
        d = dataclasses.asdict(self)
        d["speeds"] = [float(k) for k in self.speeds]
        d["splits"] = [float(s) for s in self.splits]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "GenerateConfig":
        """Inverse of `to_dict` (unknown keys are an `InputError`)."""
        known = {f.name for f in dataclasses.fields(cls)}
        extra = set(d) - known
        if extra:
            raise InputError(f"unknown config keys {sorted(extra)}")
        d = dict(d)
        if "speeds" in d:
            d["speeds"] = tuple(float(k) for k in d["speeds"])
        if "splits" in d:
            d["splits"] = tuple(float(s) for s in d["splits"])
        return cls(**d)

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of `to_dict` (identifies the dataset content)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()


def make_config(scene: str, speeds: Sequence[float], sequences: int, duration_s: float,
                splits: Sequence[float], resolution: str, seed: int, dvs: str = "realistic", frames: bool = False,
                label_hz: float = 60.0, lambda_px: float = 1.0, lambda_scaling: str = "speed",
                lambda_max_px: float = 4.0) -> GenerateConfig:
    """Build and validate a config from CLI-style values (duration in s, resolution 'WxH')."""
    w, h = parse_resolution(resolution)
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise InputError(f"--duration must be > 0 s, got {duration_s}")
    cfg = GenerateConfig(scene=scene, speeds=tuple(float(k) for k in speeds), sequences=int(sequences),
                         duration_us=int(round(duration_s * 1e6)), splits=tuple(float(s) for s in splits),
                         width=w, height=h, seed=int(seed), dvs=dvs, frames=bool(frames), label_hz=float(label_hz),
                         lambda_px=float(lambda_px), lambda_scaling=str(lambda_scaling),
                         lambda_max_px=float(lambda_max_px))
    return cfg.validate()
