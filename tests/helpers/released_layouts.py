"""Writers for the real datasets' folder layouts *as released* (used by tests/chronofuse/test_datasets_released.py).

Each writer follows a public source, named in its docstring; tests write these into ``tmp_path``. The one binary
fixture that cannot be written here is the ECF-compressed Prophesee HDF5 file (``tests/fixtures/fred_events.hdf5``,
made by ``tests/fixtures/make_prophesee_hdf5.py`` with Prophesee's own codec); its events are `ecf_fixture_events`.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from paths import FIXTURES

ECF_FIXTURE = FIXTURES / "fred_events.hdf5"
#: CD events per HDF5 chunk in Metavision's HDF5EventFileWriter (openeb hdf5_event_file_writer.cpp, kChunkSize)
PSEE_CHUNK = 16384
#: /CD/events record (openeb hdf5_event_file_writer.cpp: x, y NATIVE_USHORT, p NATIVE_SHORT, t NATIVE_LLONG; 16 B)
PSEE_CD_DTYPE = np.dtype({"names": ["x", "y", "p", "t"], "formats": ["<u2", "<u2", "<i2", "<i8"],
                          "offsets": [0, 2, 4, 8], "itemsize": 16})


def ecf_fixture_events() -> np.ndarray:
    """The CD events stored in ``fixtures/fred_events.hdf5`` (a closed formula, no random numbers).

    20 254 events in 4 500 groups: group g has 1–8 events at one time t (µs) on one row y with consecutive x (px),
    which is what a sensor emits and what ECF packs; times 1 000 .. 270 954 µs, 1280×720, p ∈ {0, 1}.
    """
    g = np.arange(4500, dtype=np.int64)
    size = 1 + (g * 7) % 8
    t = 1000 + g * 60 + (g % 3) * 7
    gi = np.repeat(g, size)
    k = np.arange(gi.size) - np.repeat(np.cumsum(size) - size, size)  # index inside the group
    ev = np.zeros(gi.size, PSEE_CD_DTYPE)
    ev["t"] = t[gi]
    ev["y"] = (gi // 3) % 720
    ev["x"] = (gi * 13) % 1272 + k
    ev["p"] = (gi // 2) % 2
    return ev


# ---------------------------------------------------------------------------------------------------------------
# EVT 3.0 (docs.prophesee.ai "EVT 3.0 Format"): 16-bit little-endian words, type in bits 15..12
def encode_evt3(t, x, y, p, height: int = 720, width: int = 1280, header: bool = True, time_high_from: int = 0,
                trigger_every: int = 0) -> bytes:
    """Spec-exact EVT3 words for events sorted by t (µs), as a camera writes them.

    The stream starts with TIME_HIGH ``time_high_from`` (a camera's clock does not start at 0: the first
    TIME_HIGH of a real recording is its time since the sensor started, in 4096-µs periods) and emits one
    TIME_HIGH per period; the 12-bit TIME_HIGH wraps every 2^24 µs. Events before ``time_high_from << 12`` are
    not allowed. `trigger_every` > 0 interleaves an EXT_TRIGGER word after every that many events.
    """
    t, x, y, p = (np.asarray(a, np.int64) for a in (t, x, y, p))
    words: list[int] = []
    period = time_high_from - 1
    if t.size and t[0] >> 12 < time_high_from:
        raise ValueError("events before the first TIME_HIGH")
    low = y_cur = None
    i, n = 0, t.size
    if n == 0:
        words.append(0x8000 | (time_high_from & 0xFFF))
    while i < n:
        while period < t[i] >> 12:
            period += 1
            words.append(0x8000 | (period & 0xFFF))
            low = None
        if low != t[i] & 0xFFF:
            low = int(t[i] & 0xFFF)
            words.append(0x6000 | low)
        if y_cur != y[i]:
            y_cur = int(y[i])
            words.append(0x0000 | y_cur)
        j = i + 1  # same (t, y, p) with increasing x within 12 px -> a vector
        while j < n and t[j] == t[i] and y[j] == y[i] and p[j] == p[i] and x[j] > x[j - 1] and x[j] - x[i] < 12:
            j += 1
        if j - i >= 2:
            words.append(0x3000 | (int(p[i]) << 11) | int(x[i]))
            mask = 0
            for k in range(i, j):
                mask |= 1 << int(x[k] - x[i])
            words.append((0x5000 | mask) if mask < 256 and x[j - 1] - x[i] < 8 else (0x4000 | mask))
        else:
            words.append(0x2000 | (int(p[i]) << 11) | int(x[i]))
        if trigger_every and i // trigger_every != j // trigger_every:
            words.append(0xA000 | (1 << 8) | (i // trigger_every) % 2)
        i = j
    head = (f"% camera_integrator_name Prophesee\n% evt 3.0\n% format EVT3;height={height};width={width}\n"
            f"% geometry {width}x{height}\n% end\n").encode() if header else b""
    return head + struct.pack(f"<{len(words)}H", *words)


def write_tmp_index(raw: Path, ts_shift_us: int, size: int | None = None) -> Path:
    """A Metavision index ``<raw>.tmp_index`` (openeb i_events_stream.cpp): a ``% key value`` header in key order
    with ``ts_shift_us`` and ``size`` (the .raw's byte size), ``% end``, then binary bookmarks (here one, plus the
    magic-number record; readers of the shift never look at them)."""
    raw = Path(raw)
    fields = {"bookmark_period_us": "2000", "camera_integrator_name": "Prophesee", "evt": "3.0",
              "format": "EVT3;height=720;width=1280", "geometry": "1280x720", "hal_plugin_version": "5.1.0",
              "hal_version": "5.1.0", "index_version": "2.0", "platform": "Linux",
              "size": str(raw.stat().st_size if size is None else size), "ts_shift_us": str(ts_shift_us)}
    head = "".join(f"% {k} {v}\n" for k, v in sorted(fields.items())) + "% end\n"
    out = raw.with_name(raw.name + ".tmp_index")
    out.write_bytes(head.encode() + struct.pack("<qQQ", 0, 0, 0) * 2)
    return out


# ---------------------------------------------------------------------------------------------------------------
# EV-Flying (MagriniGabriele/Ev-Flying README): {Train,Test}/<id>/<id>.npy + coordinates.txt + tracks.txt
def evflying_array(n: int, t_max_us: int, seed: int, width: int = 1280, height: int = 720) -> np.ndarray:
    """float64 N×6 ``x, y, p, t_us, id, class`` as the released ``<id>.npy`` (id -1 / class 0 = background)."""
    rng = np.random.default_rng(seed)
    a = np.zeros((n, 6), np.float64)
    a[:, 0] = rng.integers(0, width, n)
    a[:, 1] = rng.integers(0, height, n)
    a[:, 2] = rng.integers(0, 2, n)
    a[:, 3] = np.sort(rng.integers(0, t_max_us, n))
    obj = rng.random(n) < 0.3
    a[:, 4] = np.where(obj, rng.integers(0, 3, n), -1)
    a[:, 5] = np.where(obj, 1 + a[:, 4] % 3, 0)  # object id k has class 1 + k % 3
    return a
