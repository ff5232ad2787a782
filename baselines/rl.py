"""RL agents (stable-baselines3 SAC and PPO) on the hri-gym tasks: training, shipping, loading."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import hri_gym  # noqa: F401  (registers the envs)
from hri_gym.validation import did_you_mean

#: Task name -> registered env id.
TASKS: dict[str, str] = {
    "static_target": "hri_gym/StaticTarget-v0",
    "pick_place": "hri_gym/PickPlace-v0",
}
#: ``ppo_lag``: PPO-Lagrangian (baselines/lagrangian.py), a PPO model trained on
#: ``reward - lambda * cost`` with ``lambda`` adapted to a cost limit. ``ppo_bc``: PPO started
#: from a policy pre-trained by DAgger on a scripted teacher (baselines/imitation.py), then
#: fine-tuned on the task's reward.
ALGORITHMS = ("sac", "ppo", "ppo_lag", "ppo_bc")
#: ``none``: trained on the bare env (the policy learns unsafely); ``vfi``: trained behind the
#: VFI filter (constant-velocity prediction), as it will be evaluated.
REGIMES = ("none", "vfi")
#: Where the shipped policies live: ``<task>-<algo>-<regime>.zip`` and its ``.json`` record.
POLICY_DIR = Path(__file__).parent / "policies"

#: Hyperparameters per algorithm (small networks: 2 x 64 units).
HYPERPARAMETERS: dict[str, dict[str, Any]] = {
    "sac": {
        "learning_rate": 3e-4,
        "buffer_size": 200_000,
        "learning_starts": 1_000,
        "batch_size": 128,
        "gamma": 0.98,
        "tau": 0.01,
        "train_freq": 1,
        "gradient_steps": 1,
        "policy_kwargs": {"net_arch": [64, 64]},
    },
    "ppo": {
        "learning_rate": 3e-4,
        "n_steps": 1024,
        "batch_size": 256,
        "n_epochs": 10,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "clip_range": 0.2,
        "ent_coef": 0.0,
        # The action bounds are 0.5 m/s: start with a narrow exploration noise.
        "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -1.0},
    },
}
HYPERPARAMETERS["ppo_lag"] = HYPERPARAMETERS["ppo"]
# 2 x 256: the width every imitation run of issue 18 used (2 x 512 placed no more cubes; 2 x 64
# was not tried). The slower rate and narrower noise are meant to keep PPO near what was
# imitated; that PPO then keeps the skill is not measured (RUNS.md, session 5).
HYPERPARAMETERS["ppo_bc"] = HYPERPARAMETERS["ppo"] | {
    "learning_rate": 1e-4, "policy_kwargs": {"net_arch": [256, 256], "log_std_init": -2.0},
}
#: The filter of the ``vfi`` regime, in training and in evaluation.
VFI_OPTIONS: dict[str, Any] = {"predictor": "constant_velocity", "k_sigma": 0.0, "eta_d": 1.0, "jacobians": 3}


class AgentError(ValueError):
    """A policy file, algorithm or task that cannot be used."""


def _choose(kind: str, name: str, options: tuple[str, ...] | list[str]) -> str:
    if name not in options:
        hint = did_you_mean(name, options)
        raise AgentError(f"unknown {kind} {name!r}{hint}; choose from: {', '.join(options)}")
    return name


def algorithm_class(algo: str) -> Any:
    """The stable-baselines3 class of ``algo`` (``"sac"`` or ``"ppo"``)."""
    _choose("algorithm", algo, ALGORITHMS)
    try:
        import stable_baselines3 as sb3
    except ImportError:
        raise ImportError(
            'the RL baselines need stable-baselines3: pip install "hri-gym[rl]"'
        ) from None
    return {"sac": sb3.SAC, "ppo": sb3.PPO, "ppo_lag": sb3.PPO, "ppo_bc": sb3.PPO}[algo]


def make_env(task: str, regime: str, seed: int | None = None, **env_options: Any) -> gym.Env:
    """One env of ``task`` (see :data:`TASKS`), behind the VFI filter for the ``vfi`` regime."""
    _choose("task", task, list(TASKS))
    _choose("regime", regime, REGIMES)
    env = gym.make(TASKS[task], **env_options)
    if regime == "vfi":
        from hri_gym.humans.prediction import ConstantVelocityPredictor
        from hri_gym.safety import SafetyFilter

        opts = {k: v for k, v in VFI_OPTIONS.items() if k != "predictor"}
        env = SafetyFilter(env, predictor=ConstantVelocityPredictor(), **opts)
    if seed is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
    return env


def task_of(env_id: str) -> str:
    """The task name (see :data:`TASKS`) of a registered env id."""
    for task, registered in TASKS.items():
        if registered == env_id:
            return task
    raise AgentError(f"no RL task runs in {env_id!r}; tasks: {', '.join(f'{t} ({i})' for t, i in TASKS.items())}")


def policy_path(task: str, algo: str, regime: str, folder: Path | None = None, seed: int | None = None) -> Path:
    """The shipped policy file of ``(task, algo, regime)`` (in :data:`POLICY_DIR` by default):
    ``<task>-<algo>-<regime>-s<seed>.zip`` for a policy seed, ``<task>-<algo>-<regime>.zip``
    (the single policies shipped before seeds) for ``seed=None``."""
    _choose("task", task, list(TASKS))
    _choose("algorithm", algo, ALGORITHMS)
    _choose("regime", regime, REGIMES)
    suffix = "" if seed is None else f"-s{int(seed)}"
    return (POLICY_DIR if folder is None else folder) / f"{task}-{algo}-{regime}{suffix}.zip"


def policy_seeds(task: str, algo: str, regime: str, folder: Path | None = None) -> list[int | None]:
    """The policy seeds shipped for ``(task, algo, regime)``, sorted; ``[None]`` when only the
    unseeded file of before is there, ``[]`` when there is none."""
    base = policy_path(task, algo, regime, folder)
    pattern = re.compile(re.escape(base.stem) + r"-s(\d+)\.zip$")
    seeds = sorted(int(m.group(1)) for p in base.parent.glob(base.stem + "-s*.zip") if (m := pattern.match(p.name)))
    if seeds:
        return list(seeds)
    return [None] if base.is_file() else []


def normalizer_path(policy: Path) -> Path:
    """The observation normaliser saved beside a policy file."""
    return policy.with_suffix(".vecnormalize.pkl")


def _space_text(space: gym.Space) -> str:
    if isinstance(space, gym.spaces.Box):
        return f"Box{space.shape}"
    return repr(space)


def _same_box(a: gym.Space, b: gym.Space) -> bool:
    if not (isinstance(a, gym.spaces.Box) and isinstance(b, gym.spaces.Box)):
        return a == b
    return a.shape == b.shape and np.allclose(a.low, b.low) and np.allclose(a.high, b.high)


@dataclass
class Agent:
    """A trained policy that acts like the scripted ones: ``agent(obs, info) -> action``.

    Attributes:
        model: the stable-baselines3 model.
        record: how it was made (the ``.json`` beside the ``.zip``), or ``{}``.
        path: the policy file.
        obs_mean, obs_var, clip_obs: the observation normaliser of training (None: raw).
    """

    model: Any
    record: dict[str, Any]
    path: Path
    obs_mean: np.ndarray | None = None
    obs_var: np.ndarray | None = None
    clip_obs: float = 10.0
    epsilon: float = 1e-8
    #: ``"features"`` / ``"features_near"``: the policy takes the raw observation with
    #: :func:`baselines.wrappers.task_features` appended (record key ``observation``).
    observation: str = "raw"
    task: str | None = None

    def reset(self) -> None:
        pass

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.observation != "raw" and self.task is not None:
            from .wrappers import task_features

            obs = task_features(self.task, obs, near=self.observation == "features_near")
        if self.obs_mean is None or self.obs_var is None:
            return obs
        z = (np.asarray(obs, dtype=float) - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def __call__(self, obs: np.ndarray, info: Any = None) -> np.ndarray:
        action, _ = self.model.predict(self.normalize(obs), deterministic=True)
        return np.asarray(action, dtype=float)


def load_agent(path: str | Path, env: gym.Env | None = None, algo: str | None = None) -> Agent:
    """Load a policy file; with ``env``, check that it was trained for that env's spaces.

    The algorithm comes from ``algo``, else from the record beside the file, else from the
    file name (``...-sac-...``).

    Raises:
        AgentError: a missing or unreadable file, an unknown algorithm, or spaces that do not
            match ``env``'s.
    """
    path = Path(path)
    if not path.is_file():
        raise AgentError(f"no policy file {path}; train one with `python -m baselines.train`")
    record_path = path.with_suffix(".json")
    record: dict[str, Any] = {}
    if record_path.is_file():
        try:
            record = json.loads(record_path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise AgentError(f"{record_path}: not a readable policy record ({err})") from None
    if algo is None:
        algo = record.get("algo")
    if algo is None:
        found = re.search(r"(?:^|[-_])(sac|ppo_lag|ppo_bc|ppo)(?:[-_.]|$)", path.stem)
        if not found:
            raise AgentError(f"{path}: cannot tell the algorithm; pass algo='sac' or 'ppo'")
        algo = found.group(1)
    cls = algorithm_class(_choose("algorithm", str(algo), ALGORITHMS))
    try:
        model = cls.load(path, device="cpu")
    except Exception as err:
        raise AgentError(f"{path}: not a {str(algo).upper()} policy file ({type(err).__name__}: {err})") from None
    agent = Agent(model=model, record=record, path=path, observation=str(record.get("observation", "raw")))
    if agent.observation != "raw":
        agent.task = record.get("task") or task_of(str(record.get("env")))
    norm = normalizer_path(path)
    if norm.is_file():
        import pickle

        try:
            with norm.open("rb") as f:
                vecnorm = pickle.load(f)
            agent.obs_mean = np.asarray(vecnorm.obs_rms.mean, dtype=float)
            agent.obs_var = np.asarray(vecnorm.obs_rms.var, dtype=float)
            agent.clip_obs = float(vecnorm.clip_obs)
            agent.epsilon = float(vecnorm.epsilon)
        except Exception as err:
            raise AgentError(f"{norm}: not a readable observation normaliser ({type(err).__name__}: {err})") from None
        if agent.obs_mean.shape != model.observation_space.shape:
            raise AgentError(
                f"{norm} normalises observations of shape {agent.obs_mean.shape}, but {path.name} "
                f"takes {model.observation_space.shape}: the two files are from different runs"
            )
    if env is not None:
        env_obs = env.observation_space
        if agent.observation != "raw" and agent.task is not None and isinstance(env_obs, gym.spaces.Box):
            from .wrappers import feature_size

            n = env_obs.shape[0] + feature_size(agent.task, agent.observation)
            env_obs = gym.spaces.Box(-np.inf, np.inf, (n,), dtype=np.float64)
        for what, mine, theirs in (
            ("observation", model.observation_space, env_obs),
            ("action", model.action_space, env.action_space),
        ):
            if not _same_box(mine, theirs):
                trained_for = record.get("env", "another environment")
                raise AgentError(
                    f"{path} was trained for {trained_for} with {what} space {_space_text(mine)}, "
                    f"but this env's is {_space_text(theirs)}: use the policy made for this task "
                    "or train one for it"
                )
    return agent


def load_shipped(
    task: str, algo: str, regime: str, env: gym.Env | None = None, seed: int | None = None
) -> Agent:
    """The shipped policy of ``(task, algo, regime)`` and policy ``seed`` (see :func:`policy_path`)."""
    return load_agent(policy_path(task, algo, regime, seed=seed), env=env, algo=algo)
