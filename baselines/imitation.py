"""Imitation pre-training of an RL policy: DAgger from a scripted teacher of the observation.

PPO and SAC from scratch place no cube in their budgets here (issue 18: 0 cycles after 1M PPO
steps), because a pick needs a long exact sequence (approach along the gripper's axis, close,
lift) before the first reward for it. ``--algo ppo_bc`` of ``baselines.train`` starts PPO from
a policy that has learned the sequence by DAgger (Ross, Gordon & Bagnell 2011) and then
fine-tunes it on the task's own reward; the task, its reward and its metrics stay as they are.

* The teacher (:class:`PickPlaceTeacher`, :class:`TargetTeacher`) is a function of the raw
  observation alone, so it can label any state the learner reaches (a phase kept in memory,
  as in :class:`hri_gym.policies.PickPlaceSequencer`, labels only its own trajectories).
* Each DAgger round runs the learner (the teacher's action in a share ``beta`` of the steps,
  falling to 0), labels every visited state with the teacher's action, adds them to the data
  set and refits the policy's mean action to all of it.
* The observation normaliser is fitted to the first round's states and then frozen, for the
  rounds and for PPO after them (the policy is a function of the normalised input, and the
  imitation placed no cube once PPO's rollouts had moved the statistics under it).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hri_gym.envs.pick_place_v0 import approach_direction
from hri_gym.policies import GoToTarget

from .wrappers import CUBE, EE, TARGET_REL

#: Index of the "gripper holds the cube" flag in PickPlace-v0's observation.
HOLDING = 24
#: Distance off the approach line (m) within which the teacher aims at the target itself.
FUNNEL_SLACK = 0.003
#: The teacher's lift above the pick point before the cube counts as carried (m).
LIFT = np.array((0.0, 0.0, 0.03))


class TargetTeacher:
    """Static target: the go-to-target law on the observation's ``target - ee``."""

    def __init__(self, eta: float = 2.0, max_speed: float = 0.5) -> None:
        self.law = GoToTarget(eta=eta, max_speed=max_speed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        ee = obs[EE]
        return self.law.velocity(ee, ee + obs[TARGET_REL])


class PickPlaceTeacher:
    """Pick-and-place from the observation alone: which step of the cycle comes next is read
    off the state (the target is the cube unless it is carried; the holding flag; where the
    end-effector is on the approach line), not remembered.

    It aims at a point on the approach line through the target
    (:func:`~hri_gym.envs.pick_place_v0.approach_direction`), back from the target by ``funnel``
    times its distance off that line beyond :data:`FUNNEL_SLACK` (at most ``clearance``):
    from afar it comes to the point
    before the target, on the line it goes in, beside the cube it backs out. Within
    ``grasp_tolerance`` of the cube it closes; with the cube within ``release_tolerance`` of
    the destination it opens; holding a cube not yet carried, it lifts it. While carrying,
    "where it is" is the cube's position, not the hand's: a grasp off the cube's centre must
    not leave the cube short. It never moves slower than ``min_speed`` more than 2 mm from its
    aim. Gripper: +1 closed, -1 open.

    The release tolerance is twice the sequencer's 6 mm so that an imitation's error stays
    inside it: imitating a 6 mm teacher, the policy stalled about 8 mm from the destination,
    holding the cube, where its velocity errors (~1 cm/s) match the teacher's own speed there.
    The grasp keeps 6 mm: closing 12 mm off the cube's centre, the imitation dropped the cube
    while carrying it. A first teacher that switched between the two aim points (before the
    target; the target once on the line) placed 4 cubes in 20 s, but its imitations stalled
    where the switch is; this one places 4 too (seeds 0-2, with and without the person, at
    250 Hz, 500 Hz (training) and 1 kHz control (evaluation); measured).
    """

    def __init__(
        self, clearance: float = 0.08, grasp_tolerance: float = 0.006, release_tolerance: float = 0.012,
        funnel: float = 4.0, max_speed: float = 0.4, min_speed: float = 0.03,
    ) -> None:
        self.clearance, self.funnel, self.min_speed = clearance, funnel, min_speed
        self.grasp_tolerance, self.release_tolerance = grasp_tolerance, release_tolerance
        self.law = GoToTarget(eta=3.0, max_speed=max_speed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        ee, cube = obs[EE], obs[CUBE]
        target = ee + obs[TARGET_REL]
        # Not carried, the target is the cube itself (both from the same state, to rounding).
        carrying = float(np.linalg.norm(target - cube)) > 1e-4
        # Carried, it is the cube that must reach the destination: the hand moves as the cube
        # should (a grasp off the cube's centre would otherwise leave the cube short of it).
        moved = cube if carrying else ee
        approach = approach_direction(target)
        # A funnel onto the approach line: the aim point lies back along the line by
        # ``funnel`` times the distance off it (at most ``clearance``), so the velocity field is
        # continuous in the state (an imitation averages a switch between two goals into a
        # stall between them) and, near the target but off the line, it backs out.
        rel = moved - target
        off = float(np.linalg.norm(rel - float(np.dot(rel, approach)) * approach))
        # Within FUNNEL_SLACK of the line it aims at the target itself: otherwise the aim
        # point's back-off (4 x 2 mm) would hold the hand just outside the grasp tolerance.
        goal = target - min(self.funnel * max(off - FUNNEL_SLACK, 0.0), self.clearance) * approach
        tolerance = self.release_tolerance if carrying else self.grasp_tolerance
        near = float(np.linalg.norm(rel)) < tolerance
        if carrying:
            grip = -1.0 if near else 1.0
        elif obs[HOLDING] > 0.5:
            goal, grip = target + LIFT, 1.0
        else:
            grip = 1.0 if near else -1.0
        v = self.law.velocity(moved, goal)
        # No creeping: the proportional law slows to ~1 cm/s where the grasp is decided, as slow
        # as an imitation's errors, and the imitations stalled there. Above ``min_speed`` the
        # error is a small share of the command; within 2 mm of the goal (0.6 mm a step at
        # 3 cm/s and 50 Hz) the law's own speed holds it there.
        speed, gap = float(np.linalg.norm(v)), float(np.linalg.norm(goal - moved))
        if gap > 0.002 and speed < self.min_speed:
            v *= self.min_speed / max(speed, 1e-12)
        return np.concatenate((v, (grip,)))


TEACHERS = {"static_target": TargetTeacher, "pick_place": PickPlaceTeacher}


@dataclass(frozen=True)
class DaggerConfig:
    """Settings of :func:`dagger`.

    Attributes:
        rounds: DAgger rounds after the teacher's own (round 0).
        episodes: episodes per round.
        beta0: share of steps the teacher acts in round 1, falling linearly to 0 at the last.
        noise: std of the Gaussian added to the executed velocity in round 0 (m/s), so the
            teacher's data already show recoveries.
        epochs: passes over the data set per refit; batch: minibatch size; lr: Adam's rate.
        gripper_weight: weight of the gripper's squared error against a velocity's (m/s):
            a 1 cm/s velocity error costs what a 0.03 gripper error does. At 1 the gripper's
            errors at its switches (up to 2) took the fit and the imitations stalled where the
            teacher's velocity is a few cm/s; at 0.01 they stopped at the cube, open.
    """

    rounds: int = 6
    episodes: int = 10
    beta0: float = 0.5
    noise: float = 0.1
    epochs: int = 15
    batch: int = 256
    lr: float = 1e-3
    gripper_weight: float = 0.1


@dataclass
class DaggerLog:
    """What each round did: steps added, mean places/final error of its episodes, loss."""

    rounds: list[dict[str, float]] = field(default_factory=list)
    wall_s: float = 0.0


def _rollout(env: Any, act: Any, teacher: Any, episodes: int, beta: float, noise: float,
             rng: np.random.Generator, seed: int) -> tuple[list[np.ndarray], list[np.ndarray], list[Any]]:
    """Run ``episodes`` with the learner ``act`` (the teacher in a share ``beta`` of the steps,
    velocity noise ``noise``); every state with the teacher's label, and each episode's last info."""
    states, labels, ends = [], [], []
    low, high = env.action_space.low, env.action_space.high
    for e in range(episodes):
        obs, info = env.reset(seed=seed + e)
        done = False
        while not done:
            label = teacher(obs)
            states.append(np.asarray(obs, dtype=np.float64))
            labels.append(label)
            action = label.copy() if rng.random() < beta else np.asarray(act(obs), dtype=float)
            if noise > 0:
                action[:3] += rng.normal(0.0, noise, 3)
            obs, _, terminated, truncated, info = env.step(np.clip(action, low, high))
            done = terminated or truncated
        ends.append(info)
    return states, labels, ends


def mean_action(policy: Any, obs: Any) -> Any:
    """A stable-baselines3 actor-critic ``policy``'s mean action on normalised ``obs`` (a
    torch tensor ``(n, obs)``): what is fitted, and what the learner does in the rounds."""
    features = policy.extract_features(obs, policy.pi_features_extractor)
    return policy.action_net(policy.mlp_extractor.forward_actor(features))


def fit(policy: Any, x: np.ndarray, y: np.ndarray, cfg: DaggerConfig, seed: int) -> float:
    """Fit a stable-baselines3 actor-critic ``policy``'s mean action to ``y`` on the normalised
    observations ``x``; the last epoch's mean weighted squared error."""
    import torch

    xt, yt = torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(y, dtype=torch.float32)
    weight = torch.ones(yt.shape[1])
    if yt.shape[1] > 3:
        weight[3:] = cfg.gripper_weight
    opt = torch.optim.Adam(actor_parameters(policy)[:-1], lr=cfg.lr)  # the mean, not the noise
    gen = torch.Generator().manual_seed(seed)
    loss_sum = 0.0
    for _ in range(cfg.epochs):
        loss_sum = 0.0
        for idx in torch.randperm(len(xt), generator=gen).split(cfg.batch):
            mean = mean_action(policy, xt[idx])
            loss = (((mean - yt[idx]) ** 2) * weight).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_sum += loss.item() * len(idx)
    return loss_sum / len(xt)


def dagger(model: Any, normalizer: Any, env: Any, task: str, cfg: DaggerConfig, seed: int) -> DaggerLog:
    """Pre-train ``model``'s policy (stable-baselines3 PPO) by DAgger on ``env`` (one env with
    the training aids, observations as the policy takes them, unnormalised); ``normalizer``:
    the ``VecNormalize`` the model trains behind, fitted here and then left to PPO."""
    import torch

    teacher = TEACHERS[task]()
    rng = np.random.default_rng(seed)
    policy = model.policy
    log = DaggerLog()
    t0 = time.perf_counter()

    def act(obs: np.ndarray) -> np.ndarray:
        z = normalizer.normalize_obs(np.asarray(obs, dtype=np.float64)[None])
        with torch.no_grad():
            return mean_action(policy, torch.as_tensor(z, dtype=torch.float32))[0].numpy()

    states: list[np.ndarray] = []
    labels: list[np.ndarray] = []
    for k in range(cfg.rounds + 1):
        beta = 1.0 if k == 0 else cfg.beta0 * (cfg.rounds - k) / max(cfg.rounds - 1, 1)
        s, a, ends = _rollout(env, act, teacher, cfg.episodes, beta, cfg.noise if k == 0 else 0.0, rng,
                              seed * 10_000 + k * cfg.episodes)
        states += s
        labels += a
        x = np.asarray(states)
        if k == 0:  # the normaliser of the whole run: fitted once, then frozen for the rounds
            normalizer.obs_rms.mean, normalizer.obs_rms.var = x.mean(axis=0), x.var(axis=0)
            normalizer.obs_rms.count = float(len(x))
        loss = fit(policy, normalizer.normalize_obs(x), np.asarray(labels), cfg, seed + k)
        log.rounds.append({
            "round": k, "beta": round(beta, 3), "steps_added": len(s), "data_set": len(x), "loss": loss,
            "places_mean": float(np.mean([i.get("places", 0) for i in ends])),
            "target_error_mean": float(np.mean([i.get("target_error", np.nan) for i in ends])),
        })
    log.wall_s = time.perf_counter() - t0
    return log


def actor_parameters(policy: Any) -> list[Any]:
    """The parameters of a stable-baselines3 actor-critic policy's action distribution."""
    return [*policy.pi_features_extractor.parameters(), *policy.mlp_extractor.policy_net.parameters(),
            *policy.action_net.parameters(), policy.log_std]


def critic_warmup(steps: int) -> Any:
    """A stable-baselines3 callback that holds the actor fixed for PPO's first ``steps`` env
    steps, so that the value function, new after imitation, is fitted to the imitated policy
    before its advantages move that policy (with a random critic PPO's first updates follow
    noise away from what was imitated)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class CriticWarmup(BaseCallback):
        def _set(self, trainable: bool) -> None:
            for p in actor_parameters(self.model.policy):
                p.requires_grad_(trainable)

        def _on_training_start(self) -> None:
            self._set(self.num_timesteps > steps)

        def _on_rollout_end(self) -> None:
            self._set(self.num_timesteps > steps)

        def _on_step(self) -> bool:
            return True

    return CriticWarmup()
