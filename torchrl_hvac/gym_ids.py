"""The gymnasium ids of the presets, registered without importing torch.

Importing ``torchrl_hvac`` registers them (it is cheap: torch loads only when an env is made).
Gymnasium 1.x has no plugin entry points; its way to make an id of a package not imported yet
is the module prefix, ``gymnasium.make("torchrl_hvac:torchrl_hvac/FourZone-v0")``, which
imports the package and so registers the ids. The env itself
(:class:`~torchrl_hvac.envs.gym.GymBuildingEnv`) is imported only when an id is made.

Examples:
    >>> from torchrl_hvac.gym_ids import register_gym_envs
    >>> import gymnasium
    >>> register_gym_envs()
    >>> "torchrl_hvac/FourZone-v0" in gymnasium.registry
    True
"""

from __future__ import annotations

GYM_IDS = {
    "torchrl_hvac/SingleZone-v0": "single_zone",
    "torchrl_hvac/FourZone-v0": "four_zone",
}


def register_gym_envs() -> None:
    """Registers the gymnasium ids (idempotent; no I/O)."""
    import gymnasium

    for gym_id, preset in GYM_IDS.items():
        if gym_id not in gymnasium.registry:
            gymnasium.register(
                id=gym_id,
                entry_point="torchrl_hvac.envs.gym:GymBuildingEnv",
                kwargs={"preset": preset},
            )
