"""`chronofuse datasets check PATH --format gen4|fred|evflying|rvt|simbench`: validate a dataset copy and print
statistics (exit 2 with a one-line message on the first hard error, or on any problem with ``--keep-going``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from chronofuse.errors import InputError

CHECK_FORMATS = ("gen4", "fred", "evflying", "rvt", "simbench")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="datasets_command", metavar="ACTION", parser_class=type(parser))
    p = sub.add_parser("check", help="validate a dataset copy (layout, dtypes, monotonic time, boxes in frame) "
                                     "and print statistics",
                       description="Validate a dataset copy and print statistics (sequences, duration, events, "
                                   "events/s, boxes per class).")
    p.add_argument("path", help="dataset root or one sequence")
    p.add_argument("--format", required=True, choices=CHECK_FORMATS, help="dataset format")
    p.add_argument("--split-file", default=None, help="FRED: text file listing the sequences to check")
    p.add_argument("--split", default=None, help="split name (FRED: splits/NAME.txt or NAME/; others: NAME/)")
    p.add_argument("--keep-going", action="store_true", help="check every sequence and summarise all problems")
    p.add_argument("--max-sequences", type=int, default=None, help="check only the first N sequences")
    p.add_argument("--cache-dir", default=None, help="FRED: where decoded EVT3 .raw files are cached")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the statistics as JSON")


def run(args: argparse.Namespace) -> int:
    from chronofuse.datasets.check import check_dataset, format_report  # noqa: PLC0415
    from chronofuse.io import atomic_write_json  # noqa: PLC0415

    if getattr(args, "datasets_command", None) != "check":
        raise InputError("missing action (try: chronofuse datasets check PATH --format fred)")
    if args.max_sequences is not None and args.max_sequences < 1:
        raise InputError(f"--max-sequences must be >= 1, got {args.max_sequences}")
    opts = {}
    path = args.path
    if args.split is not None and args.format in ("gen4", "simbench"):  # plain <root>/<split>/ folders
        path, args.split = str(Path(path) / args.split), None
    if args.split_file is not None:
        opts["split_file"] = args.split_file
    if args.split is not None:
        opts["split"] = args.split
    if args.cache_dir is not None:
        if args.format != "fred":
            raise InputError("--cache-dir applies to --format fred only")
        opts["cache_dir"] = args.cache_dir
    if args.split_file is not None and args.format != "fred":
        raise InputError("--split-file applies to --format fred only")
    report = check_dataset(path, args.format, keep_going=args.keep_going, max_sequences=args.max_sequences,
                           **opts)
    rep = report.as_dict()
    print(format_report(rep))
    if args.json:
        atomic_write_json(args.json, rep)
    if rep["problems"]:
        raise InputError(f"{len(rep['problems'])} of {len(rep['problems']) + rep['sequences']} sequences have "
                         f"problems; first: {rep['problems'][0]}")
    return 0
