"""Training aids for the RL baselines that leave the tasks as they are measured.

* :func:`task_features` / :class:`TaskFeatures`: the raw observation plus features computed
  from it alone (the end-effector's distance to its target; for pick-and-place the cube and
  the destination relative to the end-effector). A pure function of the observation, so a
  policy trained with them acts on the registered env's raw observation at evaluation
  (:class:`baselines.rl.Agent` applies it), and the registered envs' spaces stay as they are.
* :class:`RandomStart`: training episodes begin after a short random drift of the
  end-effector, so that an agent of the static target (which always starts on its target)
  sees states away from it and learns to come back, as it must after the person or the
  filter pushed it away.
* :class:`PersonCurriculum`: the person is replaced by one out of reach in a share of the
  training episodes, that share falling linearly to 0 over the first part of training.

HER (goal relabelling) is not offered: ``PickPlace-v0``'s reward is a shaped progress towards a
target that switches with the task's state (picks, places), not a function of an achieved and
a desired goal, so a ``GoalEnv`` view would have to change the reward, i.e. the task.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

#: Observation layouts of the registered envs (see their docstrings): index of the
#: end-effector position, of ``target - ee`` and (pick-and-place) of the cube position and
#: of ``destination - cube``.
EE, TARGET_REL, CUBE, DEST_REL = slice(14, 17), slice(17, 20), slice(21, 24), slice(25, 28)
#: Raw observation size per task.
RAW_SIZE = {"static_target": 57, "pick_place": 65}
#: Features appended per task.
FEATURE_SIZE = {"static_target": 1, "pick_place": 7}
#: Observation modes of training: the raw observation, or with :func:`task_features`
#: (``"features_near"``: with its near-contact features too).
OBSERVATIONS = ("raw", "features", "features_near")
#: Length scale of the near-contact features (m): ``exp(-d / NEAR_SCALE)``.
NEAR_SCALE = 0.01
#: Near-contact features appended per task in ``"features_near"`` mode.
NEAR_SIZE = {"static_target": 1, "pick_place": 2}


def feature_size(task: str, observation: str) -> int:
    """How many values :func:`task_features` appends in ``observation`` mode (0 for raw)."""
    if observation == "raw":
        return 0
    return FEATURE_SIZE[task] + (NEAR_SIZE[task] if observation == "features_near" else 0)


def task_features(task: str, obs: np.ndarray, near: bool = False) -> np.ndarray:
    """The raw observation(s) ``obs`` (``(..., n)``) with the task's features appended.

    static_target: ``||target - ee||``. pick_place: ``cube - ee`` (3), ``destination - ee`` (3),
    ``||current target - ee||``. All in metres, computed from ``obs`` only. ``near``: then
    ``exp(-||current target - ee|| / NEAR_SCALE)`` and, for pick_place,
    ``exp(-||destination - cube|| / NEAR_SCALE)``: the last centimetres, where a grasp or a
    release is decided, resolved (as distances they are a few hundredths of their spread).
    """
    obs = np.asarray(obs, dtype=np.float64)
    if obs.shape[-1] != RAW_SIZE[task]:
        raise ValueError(f"{task} observations have {RAW_SIZE[task]} values; got shape {obs.shape}")
    dist = np.linalg.norm(obs[..., TARGET_REL], axis=-1, keepdims=True)
    if task == "static_target":
        extra = dist
    else:
        ee, cube = obs[..., EE], obs[..., CUBE]
        dest = cube + obs[..., DEST_REL]
        extra = np.concatenate((cube - ee, dest - ee, dist), axis=-1)
    if near:
        close = [dist] if task == "static_target" else [dist, np.linalg.norm(obs[..., DEST_REL], axis=-1, keepdims=True)]
        extra = np.concatenate((extra, *(np.exp(-d / NEAR_SCALE) for d in close)), axis=-1)
    return np.concatenate((obs, extra), axis=-1)


class TaskFeatures(gym.ObservationWrapper[np.ndarray, np.ndarray, np.ndarray]):
    """The env's observation with :func:`task_features` appended."""

    def __init__(self, env: gym.Env, task: str, near: bool = False) -> None:
        super().__init__(env)
        self.task, self.near = task, near
        n = RAW_SIZE[task] + feature_size(task, "features_near" if near else "features")
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), dtype=np.float64)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return task_features(self.task, observation, self.near)


class RandomStart(gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
    """Begin each episode after ``0..max_steps`` steps at one random end-effector velocity.

    The drift runs through the env itself (limits, physics and the person's clock included);
    its steps are not seen by the learner. The velocity's magnitude is uniform in
    ``[0, speed]`` (m/s) in a random direction; extra action entries (the gripper) stay at
    ``gripper`` (-1: open).
    """

    def __init__(self, env: gym.Env, max_steps: int = 25, speed: float = 0.4, gripper: float = -1.0) -> None:
        super().__init__(env)
        if max_steps < 0 or speed < 0:
            raise ValueError("max_steps and speed must be >= 0")
        self.max_steps, self.speed, self.gripper = int(max_steps), float(speed), float(gripper)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        rng = self.np_random
        n = int(rng.integers(self.max_steps + 1))
        space = self.action_space
        assert isinstance(space, gym.spaces.Box)
        action = np.full(space.shape, self.gripper)
        direction = rng.normal(size=3)
        action[:3] = direction / max(float(np.linalg.norm(direction)), 1e-9) * rng.uniform(0.0, self.speed)
        for _ in range(n):
            obs, _, terminated, truncated, info = self.env.step(action)
            if terminated or truncated:
                return self.env.reset(**kwargs)
        return obs, info


class PersonCurriculum(gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
    """Swap the person for one out of reach in a falling share of the episodes.

    In episode ``k`` (counted over this env's resets) the person is out of reach with
    probability ``max(floor, 1 - k / episodes)``: all of them at first, a share ``floor`` after
    ``episodes``. ``episodes=0`` and ``floor=0`` keep the env's person throughout.
    """

    def __init__(self, env: gym.Env, episodes: int, absent: str = "out_of_reach", floor: float = 0.0) -> None:
        super().__init__(env)
        from hri_gym.humans.registry import make_human

        base = env.unwrapped
        self._present = base.human  # type: ignore[attr-defined]
        self._absent = make_human(absent, floor_z=-base.table_height)  # type: ignore[attr-defined]
        self.episodes = int(episodes)
        if not 0.0 <= floor <= 1.0:
            raise ValueError(f"floor is a probability in [0, 1]; got {floor!r}")
        self.floor = float(floor)
        self.resets = 0
        self.person_present = True

    def absent_probability(self) -> float:
        falling = 1.0 - self.resets / self.episodes if self.episodes > 0 else 0.0
        return max(self.floor, falling)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        if kwargs.get("seed") is not None:
            self.env.reset(seed=kwargs["seed"])  # seeds np_random before it is drawn from
            kwargs = {k: v for k, v in kwargs.items() if k != "seed"}
        absent = bool(self.np_random.random() < self.absent_probability())
        self.resets += 1
        self.person_present = not absent
        self.env.unwrapped.human = self._absent if absent else self._present  # type: ignore[attr-defined]
        obs, info = self.env.reset(**kwargs)
        info["person_present"] = self.person_present
        return obs, info


def wrap_for_training(
    env: gym.Env,
    task: str,
    observation: str = "raw",
    random_start: int = 0,
    person_curriculum: int = 0,
    episode_steps: int = 0,
    person_absent_share: float = 0.0,
) -> gym.Env:
    """``env`` (from :func:`baselines.rl.make_env`) with the training aids asked for:
    the person curriculum over ``person_curriculum`` episodes (and out of reach in a share
    ``person_absent_share`` of the episodes after it, or throughout), a random start of up to
    ``random_start`` steps, episodes truncated after ``episode_steps`` (0: the registered
    limit; shorter episodes give more starts per step, and truncation is not termination, so
    the learner bootstraps through it), and ``observation="features"`` or ``"features_near"``."""
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation must be one of {OBSERVATIONS}; got {observation!r}")
    if person_curriculum > 0 or person_absent_share > 0:
        env = PersonCurriculum(env, person_curriculum, floor=person_absent_share)
    if episode_steps > 0:
        env = gym.wrappers.TimeLimit(env, max_episode_steps=episode_steps)
    if random_start > 0:
        env = RandomStart(env, random_start)
    if observation != "raw":
        env = TaskFeatures(env, task, near=observation == "features_near")
    return env
