"""Shared test set-up: fixtures over the helper modules in ``tests/helpers`` and off-screen (EGL) rendering
unless the caller chose a backend.

The helper modules (`fakes`, `released_layouts`, `procs`) are importable because pytest's ``pythonpath`` option
(pyproject.toml) puts ``tests/helpers`` on ``sys.path``; test files are imported with ``--import-mode=importlib``,
so no test folder is put there (``tests/chronofuse`` and ``tests/simbench`` would otherwise shadow the packages).

Markers (pyproject.toml): ``slow`` — deselected by ``make test``, run by ``make test-all`` and ``.ci/run``.
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

import simbench.gl  # noqa: F401  (sets the GL backend, default egl, before anything imports mujoco)

from fakes import write_tiny_sequence
from procs import spawn_python

#: not test folders
collect_ignore = ["helpers", "fixtures"]


@pytest.fixture
def tiny_sequence(tmp_path: Path) -> Callable[..., tuple[np.ndarray, np.ndarray]]:
    """``tiny_sequence(folder="seq", **kw) -> (events, labels)``: writes one simbench-layout sequence with
    `fakes.write_tiny_sequence` (random events, two tracks' boxes); a relative `folder` is under ``tmp_path``."""
    def write(folder: str | Path = "seq", **kw) -> tuple[np.ndarray, np.ndarray]:
        return write_tiny_sequence(tmp_path / folder, **kw)
    return write


@pytest.fixture
def python_process() -> Iterator[Callable[..., subprocess.Popen]]:
    """``python_process(script, **popen_kw) -> Popen``: `procs.spawn_python`; whatever still runs at the end of the
    test is killed."""
    started: list[subprocess.Popen] = []

    def spawn(script: str, **popen_kw) -> subprocess.Popen:
        started.append(spawn_python(script, **popen_kw))
        return started[-1]
    yield spawn
    for proc in started:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
