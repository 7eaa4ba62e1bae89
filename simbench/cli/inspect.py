"""`simbench inspect PATH`: per split/speed statistics of a generated dataset."""

from __future__ import annotations

import argparse
import json

from chronofuse.cli.options import PERIOD_MS
from simbench.inspect import dataset_summary, format_summary


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", metavar="PATH", help="dataset root, speed/split folder, or one sequence folder")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--horizon-ms", default=PERIOD_MS, metavar="MS",
                   help=f"Δ of the centre-shift statistic (ms, default {PERIOD_MS})")


def run(args: argparse.Namespace) -> int:
    from chronofuse.errors import InputError
    from chronofuse.units import ms_to_us

    h = ms_to_us(args.horizon_ms)
    if h <= 0:
        raise InputError(f"--horizon-ms must be > 0, got {args.horizon_ms}")
    s = dataset_summary(args.path, horizon_us=h)
    print(json.dumps(s, indent=2) if args.json else format_summary(s))
    return 0
