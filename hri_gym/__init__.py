"""hri-gym: human-aware collision avoidance for robot arms (environments register on import)."""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

# Time limits at registration: 25 s and 40 s at the default 50 Hz policy rate.
_ENVS = {
    "hri_gym/StaticTarget-v0": ("hri_gym.envs.static_target_v0:StaticTargetEnv", 1250),
    "hri_gym/PickPlace-v0": ("hri_gym.envs.pick_place_v0:PickPlaceEnv", 2000),
}
for _id, (_entry, _steps) in _ENVS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry, max_episode_steps=_steps)
