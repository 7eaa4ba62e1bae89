"""The shared CLI vocabulary (`chronofuse.cli.options`) and the torch-free units module."""

from __future__ import annotations

import subprocess
import sys

import pytest

from chronofuse.cli.options import ms_arg, resolve_device
from chronofuse.errors import InputError
from chronofuse.units import DEFAULT_PERIOD_US, ms_to_us


@pytest.mark.parametrize("ms,us", [("33.333", 33333), ("33.33", 33330), ("0.0005", 1), ("1e3", 1_000_000),
                                   ("0", 0), (2.5, 2500)])
def test_ms_are_exact_decimals_rounded_half_up(ms, us):
    assert ms_to_us(ms) == us and ms_arg(str(ms), "--x-ms") == us


def test_ms_errors_name_the_flag():
    with pytest.raises(InputError, match="--horizon-ms"):
        ms_arg("fast", "--horizon-ms")
    with pytest.raises(InputError, match="--frame-ms must be >= 0.001"):
        ms_arg("0", "--frame-ms", minimum=0.001)
    with pytest.raises(InputError, match="finite"):
        ms_to_us("nan")


def test_device_names():
    assert resolve_device("cpu") == "cpu" and resolve_device("cuda:1") == "cuda:1"
    assert resolve_device("auto") in ("cpu", "cuda")
    with pytest.raises(InputError, match="--device"):
        resolve_device("tpu")


def test_units_and_period_need_no_torch():
    code = "import sys, chronofuse.units, chronofuse.cli.options; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "False" and DEFAULT_PERIOD_US == 33333
