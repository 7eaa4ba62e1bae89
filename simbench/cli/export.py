"""`simbench export IN OUT --format rvt`: RVT's preprocessed layout (stacked histograms, labels_v2)."""

from __future__ import annotations

import argparse
import json

from simbench.export_rvt import DT_MS, export_rvt


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", metavar="IN", help="dataset root, a speed_<k>x folder, or one sequence folder")
    p.add_argument("output", metavar="OUT", help="output folder (<split>/<seq>/...)")
    p.add_argument("--format", choices=["rvt"], required=True, help="target layout")
    p.add_argument("--label-period-ms", type=int, default=DT_MS,
                   help=f"spacing of labelled frames, a multiple of {DT_MS} ms (default: {DT_MS})")
    p.add_argument("--min-box-side", type=float, default=0.0, help="drop boxes with a side below this (px)")


def run(args: argparse.Namespace) -> int:
    print(json.dumps(export_rvt(args.input, args.output, args.label_period_ms, args.min_box_side)))
    return 0
