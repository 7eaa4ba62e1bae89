"""The GL backend of MuJoCo's off-screen rendering, chosen in one place.

MuJoCo reads ``MUJOCO_GL`` once, when it is first imported, and its EGL / OSMesa context reads
``PYOPENGL_PLATFORM``. `configure` sets both before that happens: ``MUJOCO_GL`` defaults to ``egl`` (headless; Mesa
llvmpipe on machines without a GPU) and a value the user set is kept; ``PYOPENGL_PLATFORM`` defaults to the same
platform when the backend is ``egl`` or ``osmesa``. The package runs it on import (``simbench/__init__.py``), so
every simbench module, and every worker process that imports simbench to run its job (process pools, Ray tasks),
has the backend set before anything imports mujoco. A script that imports mujoco before simbench calls it first.
"""

from __future__ import annotations

import os
from typing import MutableMapping

#: the backend when the user chose none
DEFAULT_BACKEND = "egl"
#: the environment variables that select the backend (`environment` returns them)
GL_VARS = ("MUJOCO_GL", "PYOPENGL_PLATFORM")
_PYOPENGL_PLATFORMS = ("egl", "osmesa")


def configure(environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Set ``MUJOCO_GL`` (default `DEFAULT_BACKEND`) and ``PYOPENGL_PLATFORM`` in `environ` (default
    ``os.environ``) where unset; returns `environment`. Idempotent; has no effect on an already imported mujoco."""
    env = os.environ if environ is None else environ
    backend = env.setdefault("MUJOCO_GL", DEFAULT_BACKEND).lower().strip()
    if backend in _PYOPENGL_PLATFORMS:
        env.setdefault("PYOPENGL_PLATFORM", backend)
    return environment(env)


def environment(environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """The GL variables of `environ` (default ``os.environ``) that are set, e.g. for a Ray ``runtime_env``."""
    env = os.environ if environ is None else environ
    return {k: env[k] for k in GL_VARS if k in env}
