"""simbench: MuJoCo scenes, off-screen rendering, DVS event simulation, speed-scaled dataset generation,
the robustness study and Gymnasium environments. Built on `chronofuse`'s public API."""

__version__ = "0.1.0"
