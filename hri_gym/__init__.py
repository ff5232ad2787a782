"""hri-gym: human-aware collision avoidance for robot arms (environments register on import)."""

import importlib
from typing import Any

from gymnasium.envs.registration import register, registry

from hri_gym import _kernel_cache

__version__ = "0.1.0"

_kernel_cache.drop_stale()  # before any compiled kernel loads (see the module)

# Time limits at registration: 25 s and 40 s at the default 50 Hz policy rate.
_ENVS = {
    "hri_gym/StaticTarget-v0": ("hri_gym.envs.static_target_v0:StaticTargetEnv", 1250),
    "hri_gym/PickPlace-v0": ("hri_gym.envs.pick_place_v0:PickPlaceEnv", 2000),
}


class _EnvCreator:
    """Entry point of a registered env: builds the class at ``path`` (``"module:Class"``).

    Not the class itself, because ``gym.make`` would read its ``metadata`` and, for
    ``render_mode="human"``, swap in its pygame window wrapper; this way the env's own clear
    error about render modes is what the user sees.
    """

    def __init__(self, path: str) -> None:
        self.path = path

    def __call__(self, **kwargs: Any) -> Any:
        module, name = self.path.split(":")
        return getattr(importlib.import_module(module), name)(**kwargs)

    def __repr__(self) -> str:
        return self.path


for _id, (_entry, _steps) in _ENVS.items():
    if _id not in registry:
        register(id=_id, entry_point=_EnvCreator(_entry), max_episode_steps=_steps)
