"""Child Python processes for the tests that interrupt or kill a running command (Linux ``/proc`` for the
process tree).

`spawn_python` starts ``python -c SCRIPT`` with this folder on the child's ``PYTHONPATH`` (so the script and its
pool workers import `fakes` as the test process does); `wait_while_running` is the poll loop those tests share;
`kill_and_assert_workers_exit` SIGKILLs the parent and checks that its workers follow it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

HELPERS = Path(__file__).resolve().parent
#: prefix of a child script: SIGINT → KeyboardInterrupt even when the test runner was started with SIGINT ignored
#: (a background job)
SIGINT_DEFAULT = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler)\n"


def spawn_python(script: str, **popen_kw) -> subprocess.Popen:
    """``python -c script`` (this interpreter) with the helpers importable; `popen_kw` go to `subprocess.Popen`."""
    env = dict(popen_kw.pop("env", os.environ))
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(HELPERS), env.get("PYTHONPATH", "")) if p)
    return subprocess.Popen([sys.executable, "-c", script], env=env, **popen_kw)


def wait_while_running(proc: subprocess.Popen, ready: Callable[[], bool], timeout_s: float,
                       interval_s: float = 0.05) -> None:
    """Poll `ready()` every `interval_s` s until it is true, `proc` exits or `timeout_s` s pass; then assert that
    `proc` still runs (a generous `timeout_s` is a hang guard, not a speed target: a loaded machine is slow)."""
    deadline = time.time() + timeout_s
    while time.time() < deadline and proc.poll() is None and not ready():
        time.sleep(interval_s)
    assert proc.poll() is None, f"the child exited (code {proc.returncode}) before the test could interrupt it"


def children(pid: int) -> set[int]:
    """Pids of the live direct children of `pid` (Linux /proc)."""
    out = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.add(int(d.name))
    return out


def alive(pid: int) -> bool:
    """Whether `pid` runs (a zombie does not)."""
    try:
        stat = (Path("/proc") / str(pid) / "stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def kill_and_assert_workers_exit(proc: subprocess.Popen, workers: set[int], grace_s: float = 5.0) -> None:
    """SIGKILL `proc`, then assert that every pid in `workers` is gone within `grace_s` s (none idles on with
    parent pid 1); survivors are killed before the assertion fails."""
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    t_kill = time.time()
    while time.time() - t_kill < grace_s and any(alive(p) for p in workers):
        time.sleep(0.05)
    survivors = [p for p in workers if alive(p)]
    for p in survivors:
        os.kill(p, signal.SIGKILL)
    assert not survivors, f"still alive {time.time() - t_kill:.1f} s after the parent's SIGKILL: {survivors}"
