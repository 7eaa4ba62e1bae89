"""`simbench timewarp IN OUT --speed k`: compress event and label timestamps by k (t' = floor(t/k))."""

from __future__ import annotations

import argparse
import json

from simbench.timewarp import timewarp


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN", help="dataset root, folder of sequences, or one sequence folder")
    p.add_argument("output", metavar="OUT", help="output folder (relative paths mirrored)")
    p.add_argument("--speed", required=True, help="factor k > 0 (exact decimal, e.g. 2 or 1.5)")


def run(args: argparse.Namespace) -> int:
    print(json.dumps(timewarp(args.input, args.output, args.speed)))
    return 0
