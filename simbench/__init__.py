"""simbench: MuJoCo scenes, off-screen rendering, DVS event simulation, speed-scaled dataset generation,
the robustness study and Gymnasium environments. Built on `chronofuse`'s public API."""

from simbench.gl import configure as _configure_gl

__version__ = "0.1.0"

_configure_gl()  # the GL backend, before any simbench module imports mujoco (simbench.gl)
