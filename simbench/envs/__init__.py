"""Gymnasium environments of simbench (registered on import of this package).

    import gymnasium as gym
    env = gym.make("simbench.envs:simbench/StreamingDetection-v0")   # imports simbench.envs, which registers
    env = gym.make("simbench/Intercept-v0")                           # after ``import simbench.envs``

Ids: ``simbench/StreamingDetection-v0`` (deterministic latency: fixed Δ or a seeded distribution),
``simbench/StreamingDetectionWallClock-v0`` (latency measured on the wall clock; ``nondeterministic=True``),
``simbench/Intercept-v0``.

Plugin note: Gymnasium 1.x no longer loads ``gymnasium.envs`` entry points (the pre-1.0 ``load_plugin_envs`` is
gone; 1.4 has no entry-point hook), so ``pyproject.toml``'s ``[project.entry-points."gymnasium.envs"]`` entry
(``simbench.envs:register_envs``) is only used by tools that still read it. What works without importing simbench
yourself is Gymnasium's ``"module:id"`` form, ``gym.make("simbench.envs:simbench/Intercept-v0")`` (also in
``gym.make_vec``), which imports this package and so registers the ids.
"""

from __future__ import annotations

ENV_IDS = ("simbench/StreamingDetection-v0", "simbench/StreamingDetectionWallClock-v0", "simbench/Intercept-v0")


def register_envs() -> None:
    """Register the simbench ids with Gymnasium (idempotent; also the ``gymnasium.envs`` entry point)."""
    from gymnasium.envs.registration import register, registry

    specs = [
        ("StreamingDetection-v0", "simbench.envs.streaming_detection:StreamingDetectionEnv", {}, False),
        ("StreamingDetectionWallClock-v0", "simbench.envs.streaming_detection:StreamingDetectionEnv",
         {"latency": "wallclock"}, True),
        ("Intercept-v0", "simbench.envs.intercept:InterceptEnv", {}, False),
    ]
    for name, entry, kwargs, nondet in specs:
        env_id = f"simbench/{name}"
        if env_id in registry:
            continue
        register(id=env_id, entry_point=entry, kwargs=kwargs, nondeterministic=nondet)


register_envs()

__all__ = ["ENV_IDS", "register_envs"]
