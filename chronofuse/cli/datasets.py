"""`chronofuse datasets check PATH --format gen4|fred|evflying|rvt|simbench`: validate a dataset copy and print a short
report (sequences, events, duration, label span vs event span, boxes per class, warnings). Exit 2 with one line on
a broken layout or the first hard error (with ``--keep-going``: after all sequences, if any had a problem)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from chronofuse.errors import InputError

CHECK_FORMATS = ("gen4", "fred", "evflying", "rvt", "simbench")
FILTER_CHOICES = ("rvt-gen4", "psee-toolbox", "none")
TIME_ORIGIN_CHOICES = ("metavision", "raw", "first_event")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="datasets_command", metavar="ACTION", parser_class=type(parser))
    p = sub.add_parser("check", help="validate a dataset copy (layout, dtypes, monotonic time, boxes in frame, "
                                     "boxes against events) and print a short report",
                       description="Validate a dataset copy and print a report: sequences, events, duration, label "
                                   "span vs event span, boxes per class, warnings (boxes in event-free time, "
                                   "clamped event times, ...). Exit 2 with one line on a broken layout.")
    p.add_argument("path", help="dataset root, one split folder or one sequence")
    p.add_argument("--format", required=True, choices=CHECK_FORMATS, help="dataset format")
    p.add_argument("--split", default=None,
                   help="FRED: canonical_train|canonical_test|challenging_train|challenging_test (files of "
                        "dataset_splits/) or a folder such as train; others: a folder below PATH (EV-Flying: "
                        "case-insensitive, test finds Test/)")
    p.add_argument("--split-file", default=None, help="FRED: a text file listing the sequence ids to check")
    p.add_argument("--splits-dir", default=None, help="FRED: folder holding canonical/ and challenging/ "
                                                       "(default PATH/dataset_splits)")
    p.add_argument("--filters", default=None, choices=FILTER_CHOICES,
                   help="gen4/rvt: evaluation box filter preset applied before counting boxes (the paper uses "
                        "rvt-gen4)")
    p.add_argument("--strict-time", action="store_true",
                   help="gen4: an event time that goes back is an error (default: clamp and count, as RVT does)")
    p.add_argument("--time-origin", default=None, choices=TIME_ORIGIN_CHOICES,
                   help="FRED: clock of the events (default metavision: the SDK's timestamp shift)")
    p.add_argument("--keep-going", action="store_true", help="check every sequence and summarise all problems")
    p.add_argument("--max-sequences", type=int, default=None, help="check only the first N sequences")
    p.add_argument("--cache-dir", default=None, help="where decoded FRED events and Gen4 time corrections are cached")
    p.add_argument("--json", action="store_true",
                   help="print the statistics as JSON instead of the report (as `simbench inspect --json`)")
    p.add_argument("--out", default=None, metavar="FILE", help="also write the statistics as JSON to FILE")


def _only(fmt: str, allowed: tuple[str, ...], flag: str) -> None:
    if fmt not in allowed:
        raise InputError(f"{flag} applies to --format {'/'.join(allowed)} only")


def _loader_options(args: argparse.Namespace) -> tuple[str, dict]:
    """The path to check and the loader options of the flags (each refused outside the formats it applies to)."""
    fmt = args.format
    opts: dict = {}
    path = args.path
    if args.split is not None and fmt in ("gen4", "simbench", "rvt"):  # plain <root>/<split>/ folders
        if not (Path(path) / args.split).is_dir():
            raise InputError(f"{path}: split folder {args.split!r} not found")
        path, args.split = str(Path(path) / args.split), None
    if args.split is not None:
        opts["split"] = args.split
    if args.split_file is not None:
        _only(fmt, ("fred",), "--split-file")
        opts["split_file"] = args.split_file
    if args.splits_dir is not None:
        _only(fmt, ("fred",), "--splits-dir")
        opts["splits_dir"] = args.splits_dir
    if args.filters is not None:
        _only(fmt, ("gen4", "rvt"), "--filters")
        opts["filters"] = args.filters
    if args.strict_time:
        _only(fmt, ("gen4",), "--strict-time")
        opts["time_order"] = "strict"
    if args.time_origin is not None:
        _only(fmt, ("fred",), "--time-origin")
        opts["time_origin"] = args.time_origin
    if args.cache_dir is not None:
        _only(fmt, ("fred", "gen4"), "--cache-dir")
        opts["cache_dir"] = args.cache_dir
    return path, opts


def run(args: argparse.Namespace) -> int:
    from chronofuse.datasets.check import check_dataset, format_report
    from chronofuse.fileio import atomic_write_json

    if getattr(args, "datasets_command", None) != "check":
        raise InputError("missing action (try: chronofuse datasets check PATH --format fred)")
    if args.max_sequences is not None and args.max_sequences < 1:
        raise InputError(f"--max-sequences must be >= 1, got {args.max_sequences}")
    path, opts = _loader_options(args)
    report = check_dataset(path, args.format, keep_going=args.keep_going, max_sequences=args.max_sequences, **opts)
    rep = report.as_dict()
    print(json.dumps(rep, indent=2) if args.json else format_report(rep))
    if args.out:
        atomic_write_json(args.out, rep)
    if rep["problems"]:
        raise InputError(f"{len(rep['problems'])} of {len(rep['problems']) + rep['sequences']} sequences have "
                         f"problems; first: {rep['problems'][0]}")
    return 0
