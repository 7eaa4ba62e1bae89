"""Shared test set-up: the helper modules here are importable (``from fakes import ...``) and not collected as
tests; rendering is off-screen (EGL) unless the caller chose a backend.

Markers (pyproject.toml): ``slow`` — deselected by ``make test``, run by ``make test-all`` and ``.ci/run``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import simbench.gl  # noqa: F401  (sets the GL backend, default egl, before anything imports mujoco)

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))  # subprocess workers get it through their own sys.path.insert / cwd

#: helper modules, not tests
collect_ignore = ["fakes.py"]
