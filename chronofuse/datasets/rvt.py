"""RVT's preprocessed layout (Gehrig & Scaramuzza, CVPR 2023; written for our data by ``simbench export --format
rvt`` and by RVT's ``scripts/genx/preprocess_dataset.py`` for Gen1/Gen4)::

    <split>/<seq>/event_representations_v2/stacked_histogram_dt=50_nbins=10/
        event_representations.h5              dataset "data" (N, 2·nbins, H, W) uint8 (Blosc via hdf5plugin)
      | event_representations_ds2_nearest.h5  the same at half resolution (RVT's Gen4 files: 640×360)
        objframe_idx_2_repr_idx.npy           (F,) label frame -> representation index
        timestamps_us.npy                     (N,) representation end times T (µs); histogram i covers T_i - dt .. T_i
    <split>/<seq>/labels_v2/labels.npz         "labels" (box array, all frames), "objframe_idx_2_label_idx" (F,)
    <split>/<seq>/labels_v2/timestamps_us.npy  (F,) label frame times (µs)

For Gen4, RVT writes only the ``_ds2_nearest`` file (``preprocess_dataset.py``: ``downsample_by_2 = True if
dataset == 'gen4'``; histograms downsampled with ``interpolate(mode='nearest-exact')``) and keeps the **labels at
full resolution** (1280×720); its loader halves them (``data/genx_utils/sequence_base.py`` →
``ObjectLabelFactory(downsample_factor=2)``, ``config/dataset/gen4.yaml: downsample_by_factor_2: True``). This
loader does the same: boxes are divided by the representation's downsampling factor (``_ds2_`` → 2), so they are
in the histograms' pixels; ``seq.meta["downsample_factor"]`` says which. When both files exist the ds2 one is
used (RVT's Gen4 setting) unless ``downsampled=False``.

This layout stores **histograms, not events**: `RVTSequence.read_events` raises `InputError`; use
`RVTSequence.read_histograms(i0, i1)` / `histogram_at(t_us)` (lazy HDF5 reads) and the usual ``labels``.
Boxes (RVT's dtype or ours, ``t``/``ts``) are converted to `BBOX_DTYPE`. ``filters=`` applies an evaluation
preset of `chronofuse.datasets.filters` (sizes scaled by the downsampling factor, as RVT's evaluation does).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401 - registers the Blosc filter
import numpy as np

from chronofuse.datasets.base import Sequence
from chronofuse.datasets.filters import DEFAULT_EVAL_FILTER, FILTER_PRESETS, get_filter
from chronofuse.datasets.gen4 import to_bbox_dtype
from chronofuse.errors import InputError

_REPR_RE = re.compile(r"^stacked_histogram_dt=(\d+)_nbins=(\d+)$")
#: representation file -> downsampling factor of its histograms (RVT ``write_event_representations``)
REPR_FILES = {"event_representations.h5": 1, "event_representations_ds2_nearest.h5": 2}


@dataclass
class RVTSequence(Sequence):
    """A `Sequence` over RVT stacked histograms (no events).

    Attributes:
        repr_timestamps_us: (N,) end time of each histogram (µs).
        objframe_idx_2_repr_idx: (F,) histogram index of each label frame.
        frame_timestamps_us: (F,) label frame times (µs).
        objframe_idx_2_label_idx: (F,) first index in ``labels`` of each label frame.
        dt_us, nbins: histogram window (µs) and temporal bins.
    """

    repr_timestamps_us: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    objframe_idx_2_repr_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    frame_timestamps_us: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    objframe_idx_2_label_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    dt_us: int = 50_000
    nbins: int = 10
    histograms: h5py.Dataset | None = None

    @property
    def num_histograms(self) -> int:
        return int(self.repr_timestamps_us.size)

    def read_histograms(self, i0: int, i1: int) -> np.ndarray:
        """Histograms ``[i0, i1)`` as (n, 2·nbins, H, W) uint8."""
        i0, i1 = max(0, int(i0)), min(self.num_histograms, int(i1))
        if self.histograms is None:
            raise InputError(f"{self.name}: sequence is closed")
        if i1 <= i0:
            return np.zeros((0,) + tuple(self.histograms.shape[1:]), np.uint8)
        try:
            return self.histograms[i0:i1]
        except OSError as exc:
            raise InputError(f"{self.path}: cannot read histograms (corrupt or truncated?): {exc}") from None

    def histogram_index_at(self, t_us: int) -> int:
        """Index of the latest histogram ending at or before `t_us` (-1 if none)."""
        return int(np.searchsorted(self.repr_timestamps_us, int(t_us), side="right")) - 1

    def histogram_at(self, t_us: int) -> np.ndarray:
        """The latest histogram ending at or before `t_us` ((2·nbins, H, W) uint8; zeros before the first)."""
        i = self.histogram_index_at(t_us)
        if i < 0:
            return np.zeros(tuple(self.histograms.shape[1:]), np.uint8)  # type: ignore[union-attr]
        return self.read_histograms(i, i + 1)[0]

    def frame_labels(self, k: int) -> np.ndarray:
        """Boxes of label frame `k`."""
        idx = self.objframe_idx_2_label_idx
        a = int(idx[k])
        b = int(idx[k + 1]) if k + 1 < idx.size else self.labels.size
        return self.labels[a:b]


def _no_events(name: str):
    def read(t0: int, t1: int) -> np.ndarray:
        raise InputError(f"{name}: the RVT layout stores stacked histograms, not events; use "
                         f"seq.read_histograms(i0, i1) or seq.histogram_at(t_us), or load the raw events")
    return read


def _load_npy(path: Path) -> np.ndarray:
    if not path.is_file():
        raise InputError(f"{path}: not found")
    try:
        return np.load(path, allow_pickle=False)
    except Exception as exc:
        raise InputError(f"{path}: cannot read ({type(exc).__name__}: {exc})") from None


def _repr_dir(path: Path, representation: str | None) -> Path:
    base = path / "event_representations_v2"
    if representation is not None:
        d = base / representation
        if not d.is_dir():
            raise InputError(f"{d}: representation folder not found")
        return d
    dirs = sorted(d for d in base.glob("stacked_histogram_dt=*_nbins=*") if d.is_dir()) if base.is_dir() else []
    if len(dirs) != 1:
        raise InputError(f"{path}: expected one event_representations_v2/stacked_histogram_dt=*_nbins=* folder, "
                         f"found {len(dirs)} (pass representation=...)")
    return dirs[0]


def _repr_file(rdir: Path, downsampled: bool | None) -> Path:
    files = {name: rdir / name for name in REPR_FILES if (rdir / name).is_file()}
    if downsampled is not None:
        name = "event_representations_ds2_nearest.h5" if downsampled else "event_representations.h5"
        if name not in files:
            raise InputError(f"{rdir / name}: not found (downsampled={downsampled}; present: "
                             f"{', '.join(files) or 'none'})")
        return files[name]
    if not files:
        raise InputError(f"{rdir}: no event_representations.h5 or event_representations_ds2_nearest.h5")
    return files.get("event_representations_ds2_nearest.h5", files.get("event_representations.h5"))


def _load_labels(lab_path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``labels_v2/labels.npz``: (`BBOX_DTYPE` labels, objframe_idx_2_label_idx int64)."""
    if not lab_path.is_file():
        raise InputError(f"{lab_path}: not found")
    try:
        with np.load(lab_path, allow_pickle=False) as z:
            missing = [k for k in ("labels", "objframe_idx_2_label_idx") if k not in z.files]
            if missing:
                raise InputError(f"{lab_path}: missing array {missing[0]!r} (has {z.files})")
            raw_labels, f2l = z["labels"], z["objframe_idx_2_label_idx"].astype(np.int64)
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"{lab_path}: cannot read ({type(exc).__name__}: {exc})") from None
    return to_bbox_dtype(raw_labels, what=str(lab_path)), f2l


def open_sequence(path: Path, representation: str | None = None, class_names: list[str] | None = None,
                  downsampled: bool | None = None, filters: str | None = None) -> RVTSequence:
    """Open an RVT-preprocessed sequence folder (see module docstring).

    Args:
        representation: the ``event_representations_v2/<name>`` folder (default: the only one).
        class_names: names of the label ids (default ``"0", "1", ...``).
        downsampled: True reads ``event_representations_ds2_nearest.h5``, False ``event_representations.h5``;
            None takes the one present (ds2 when both are).
        filters: evaluation filter preset for the labels (`chronofuse.datasets.filters`), default none.
    """
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"{path}: not an RVT sequence folder")
    rdir = _repr_dir(path, representation)
    m = _REPR_RE.match(rdir.name)
    dt_us, nbins = (int(m.group(1)) * 1000, int(m.group(2))) if m else (50_000, 10)
    repr_t = _load_npy(rdir / "timestamps_us.npy").astype(np.int64)
    f2r = _load_npy(rdir / "objframe_idx_2_repr_idx.npy").astype(np.int64)
    lab_path = path / "labels_v2" / "labels.npz"
    labels, f2l = _load_labels(lab_path)
    frame_t = _load_npy(path / "labels_v2" / "timestamps_us.npy").astype(np.int64)
    if not (f2r.size == f2l.size == frame_t.size):
        raise InputError(f"{path}: label frame arrays disagree in length (objframe_idx_2_repr_idx {f2r.size}, "
                         f"objframe_idx_2_label_idx {f2l.size}, labels_v2/timestamps_us {frame_t.size})")
    if repr_t.size and np.any(np.diff(repr_t) <= 0):
        raise InputError(f"{rdir / 'timestamps_us.npy'}: representation times not strictly increasing")
    if f2r.size and (f2r.min() < 0 or f2r.max() >= repr_t.size):
        raise InputError(f"{rdir / 'objframe_idx_2_repr_idx.npy'}: index outside [0, {repr_t.size})")
    if f2l.size and (np.any(np.diff(f2l) < 0) or f2l.min() < 0 or f2l.max() > labels.size):
        raise InputError(f"{lab_path}: objframe_idx_2_label_idx not a sorted index into labels")
    h5 = _repr_file(rdir, downsampled)
    factor = REPR_FILES[h5.name]
    box_filter = get_filter(filters, factor)
    try:
        f = h5py.File(h5, "r")
    except OSError as exc:
        raise InputError(f"{h5}: cannot open as HDF5 (truncated or corrupt?): {exc}") from None
    ds = f.get("data")
    if ds is None or ds.ndim != 4 or ds.dtype != np.uint8 or ds.shape[0] != repr_t.size or ds.shape[1] != 2 * nbins:
        f.close()
        raise InputError(f"{h5}: expected dataset 'data' ({repr_t.size}, {2 * nbins}, H, W) uint8, got "
                         f"{None if ds is None else (ds.shape, ds.dtype)}")
    if factor != 1:  # labels are stored at full resolution (RVT: ObjectLabelFactory.downsample_factor)
        labels = labels.copy()
        for k in ("x", "y", "w", "h"):
            labels[k] /= factor
    if box_filter is not None:  # per-frame label indices follow the kept boxes
        keep = box_filter.keep(labels)
        cum = np.concatenate([[0], np.cumsum(keep)])
        labels, f2l = labels[keep], cum[f2l]
    n_cls = int(labels["class_id"].max()) + 1 if labels.size else 1
    names = list(class_names) if class_names is not None else [str(i) for i in range(n_cls)]
    duration = int(repr_t[-1]) + 1 if repr_t.size else 0
    meta = {"dataset": "rvt", "representation": rdir.name, "dt_us": dt_us, "nbins": nbins,
            "window_us": dt_us, "stride_us": dt_us, "num_histograms": int(repr_t.size),
            "label_frames": int(frame_t.size), "events_available": False, "representation_file": h5.name,
            "downsample_factor": factor, "original_height": int(ds.shape[2]) * factor,
            "original_width": int(ds.shape[3]) * factor, "filters": filters or "none",
            "eval_filter": FILTER_PRESETS[DEFAULT_EVAL_FILTER].scaled(factor).as_dict()}
    return RVTSequence(name=path.name, height=int(ds.shape[2]), width=int(ds.shape[3]), duration_us=duration,
                       labels=labels, reader=_no_events(path.name), meta=meta, class_names=names, path=path,
                       closer=f.close, repr_timestamps_us=repr_t, objframe_idx_2_repr_idx=f2r,
                       frame_timestamps_us=frame_t, objframe_idx_2_label_idx=f2l, dt_us=dt_us, nbins=nbins,
                       histograms=ds)


def find_sequences(root: Path, split: str | None = None, **_options) -> list[Path]:
    """RVT sequence folders (with ``event_representations_v2`` and ``labels_v2``) below `root` (or root/split)."""
    root = Path(root)
    if split is not None:
        root = root / split
    if not root.exists():
        raise InputError(f"{root}: not found")
    if (root / "event_representations_v2").is_dir():
        return [root]
    return sorted(p.parent for p in root.rglob("event_representations_v2")
                  if p.is_dir() and (p.parent / "labels_v2").is_dir() and not p.parent.name.startswith(".tmp"))
