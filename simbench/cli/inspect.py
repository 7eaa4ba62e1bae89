"""`simbench inspect PATH`: per split/speed statistics of a generated dataset."""

from __future__ import annotations

import argparse
import json

from simbench.inspect import dataset_summary, format_summary


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", metavar="PATH", help="dataset root, speed/split folder, or one sequence folder")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def run(args: argparse.Namespace) -> int:
    s = dataset_summary(args.path)
    print(json.dumps(s, indent=2) if args.json else format_summary(s))
    return 0
