"""Timewarp: the paper's speed-up protocol for recorded data — compress time by k, ``t' = floor(t / k)``.

Applies to events (``events.h5``), labels (``labels.npy``) and optional RGB frames (``frames.h5``) of every sequence
of a dataset in our layout (a dataset root, any folder of sequences, or one sequence folder); the relative folder
structure is mirrored under the output. k is taken as an exact decimal (``Fraction("1.5") = 3/2``) and the integer
floor ``(t · den) // num`` is exact — no float rounding.

How this differs from re-simulated speed-up (``simbench generate --speeds k``):

* timewarp squeezes *everything* recorded, sensor included: the event rate per second grows by k, **and so do
  noise events per second** (shot noise, leak), refractory periods and the photoreceptor bandwidth shrink by k,
  and the sequence becomes k× shorter;
* re-simulation makes only the objects move k× faster (p_k(t) = p(k·t)): the sensor keeps its noise rates,
  refractory period and bandwidth, the duration stays the same, more frames are rendered per second of motion,
  and motion blur / latency effects of the pixel appear at the true rate.

``meta.json`` of each output sequence records ``timewarp = {speed, source}``, the new ``duration_us``,
``label_hz`` (× k) and ``effective_speed`` (speed × k).
"""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path
from typing import Any

import h5py
import hdf5plugin
import numpy as np

from chronofuse.datasets.simbench import find_sequences
from chronofuse.errors import InputError
from chronofuse.fileio import atomic_directory, atomic_write_json
from chronofuse.io import EventsReader, EventsWriter, load_labels, save_labels

#: events per read/write chunk
CHUNK = 1 << 20


def parse_factor(k: float | str | Fraction) -> Fraction:
    """k as an exact fraction (decimal text as written: '1.1' → 11/10); must be finite and > 0."""
    try:
        f = Fraction(str(k)) if not isinstance(k, Fraction) else k
    except (ValueError, ZeroDivisionError):
        raise InputError(f"--speed must be a number > 0, got {k!r}") from None
    if f <= 0:
        raise InputError(f"--speed must be > 0, got {k}")
    f = f.limit_denominator(10 ** 6)
    return f


def warp_times(t: np.ndarray, k: Fraction) -> np.ndarray:
    """``floor(t / k)`` for int64 µs times, exactly (``(t * den) // num``)."""
    t = np.asarray(t, dtype=np.int64)
    num, den = k.numerator, k.denominator
    if t.size and int(t.max()) > (2 ** 62) // den:
        raise InputError(f"timestamps up to {int(t.max())} µs too large for exact warping by {k}")
    if den == 1:
        return t // num
    return (t * den) // num


def warp_duration(duration_us: int, k: Fraction) -> int:
    """New duration ``ceil(duration / k)``: every warped time of [0, duration) lies in [0, new duration)."""
    return -((-int(duration_us) * k.denominator) // k.numerator)


def timewarp_sequence(src: Path, dst: Path, k: Fraction) -> dict[str, Any]:
    """Warp one sequence folder `src` into `dst` (written under a temporary name, renamed when complete)."""
    src, dst = Path(src), Path(dst)
    meta: dict[str, Any] = {}
    if (src / "meta.json").is_file():
        try:
            meta = json.loads((src / "meta.json").read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{src / 'meta.json'}: invalid JSON ({exc})") from None
    labels = load_labels(src / "labels.npy")
    with atomic_directory(dst, "warp") as tmp:
        with EventsReader(src / "events.h5") as r:
            duration = int(meta.get("duration_us", r.duration_us))
            new_duration = warp_duration(duration, k)
            n = r.num_events
            with EventsWriter(tmp / "events.h5", r.height, r.width) as w:
                for i in range(0, n, CHUNK):
                    ev = r.read_index(i, i + CHUNK)
                    ev["t"] = warp_times(ev["t"], k)
                    w.append(ev)
                w.close(duration_us=new_duration)
        out_labels = np.zeros(labels.size, labels.dtype)  # zeroed padding bytes: deterministic labels.npy
        for name in labels.dtype.names:
            out_labels[name] = labels[name]
        out_labels["t"] = warp_times(labels["t"], k)
        save_labels(tmp / "labels.npy", out_labels)
        if (src / "frames.h5").is_file():
            _warp_frames(src / "frames.h5", tmp / "frames.h5", k)
        speed = float(meta.get("speed", 1.0))
        meta.update({
            "duration_us": new_duration,
            "timewarp": {"speed": float(k), "speed_fraction": f"{k.numerator}/{k.denominator}",
                         "source": str(src.resolve()), "source_duration_us": duration},
            "effective_speed": speed * float(k),
        })
        if "label_hz" in meta:
            meta["label_hz"] = float(meta["label_hz"]) * float(k)
        atomic_write_json(tmp / "meta.json", meta)
    return {"events": n, "boxes": int(labels.size), "duration_us": new_duration}


def _warp_frames(src: Path, dst: Path, k: Fraction) -> None:
    with h5py.File(src, "r") as fi, h5py.File(dst, "w") as fo:
        if "frames" not in fi or "t" not in fi:
            raise InputError(f"{src}: expected /frames and /t")
        fr = fi["frames"]
        blosc = hdf5plugin.Blosc(cname="lz4", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE)
        ds = fo.create_dataset("frames", shape=fr.shape, dtype=fr.dtype, chunks=(1,) + fr.shape[1:], **blosc)
        for i in range(fr.shape[0]):
            ds[i] = fr[i]
        fo.create_dataset("t", data=warp_times(fi["t"][()], k))


def timewarp(inp: str | Path, out: str | Path, speed: float | str | Fraction) -> dict[str, Any]:
    """Warp every sequence found under `inp` (dataset root or one sequence) into `out`, mirroring relative paths.

    Returns ``{"speed", "sequences", "events", "boxes"}``. Refuses (InputError) an output inside the input or an
    output sequence folder that already exists.
    """
    k = parse_factor(speed)
    inp, out = Path(inp), Path(out)
    if not inp.exists():
        raise InputError(f"{inp}: not found")
    seqs = find_sequences(inp, require=True)
    if out.resolve() == inp.resolve() or inp.resolve() in out.resolve().parents:
        raise InputError(f"output {out} must not be inside the input {inp}")
    single = seqs == [inp]
    targets = [(s, out if single else out / s.relative_to(inp)) for s in seqs]
    for _, d in targets:
        if d.exists() and any(d.iterdir()):
            raise InputError(f"{d}: output already exists; choose another OUT")
    totals = {"speed": float(k), "sequences": 0, "events": 0, "boxes": 0}
    for s, d in targets:
        r = timewarp_sequence(s, d, k)
        totals["sequences"] += 1
        totals["events"] += r["events"]
        totals["boxes"] += r["boxes"]
    if not single and (inp / "dataset.json").is_file():
        try:
            ds = json.loads((inp / "dataset.json").read_text())
        except json.JSONDecodeError:
            ds = {}
        ds["timewarp"] = {"speed": float(k), "source": str(inp.resolve())}
        ds.pop("stats", None)
        atomic_write_json(out / "dataset.json", ds)
    return totals


__all__ = ["parse_factor", "timewarp", "timewarp_sequence", "warp_duration", "warp_times"]

