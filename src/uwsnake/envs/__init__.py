"""Gymnasium environments on the compiled uwsnake loops (issue 14; docs/envs.md).

``gymnasium.make("uwsnake/Swim-v0")``, ``"uwsnake/PathFollowing-v0"``,
``"uwsnake/ObstacleAvoidance-v0"``, registered when this package is imported. In a fresh
interpreter ``gymnasium.make("uwsnake.envs:uwsnake/Swim-v0")`` imports it first (Gymnasium's
``module:id`` form). Gymnasium 1.0 removed the plugin system that read the ``gymnasium.envs``
entry-point group (``load_plugin_envs``, Gymnasium 0.26–0.29), so no installed package can
register ids without being imported (docs/envs.md). Every environment is a closed loop of the
project's kernel blocks, fused into one compiled module and stepped one control period per call.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

__all__ = ["register_envs", "ENV_IDS"]

ENV_IDS = {
    "uwsnake/Swim-v0": "uwsnake.envs.swim:SwimEnv",
    "uwsnake/PathFollowing-v0": "uwsnake.envs.path:PathFollowingEnv",
    "uwsnake/ObstacleAvoidance-v0": "uwsnake.envs.path:ObstacleAvoidanceEnv",
}
_VECTOR = {"uwsnake/Swim-v0": "swim_vector", "uwsnake/PathFollowing-v0": "path_following_vector",
           "uwsnake/ObstacleAvoidance-v0": "obstacle_avoidance_vector"}


def register_envs() -> None:
    """Register the environments with Gymnasium (idempotent)."""
    for env_id, entry in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry, vector_entry_point=f"uwsnake.envs.vector:{_VECTOR[env_id]}")


register_envs()
