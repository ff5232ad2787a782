"""Wrappers that run a per-tick controller in an env: `SafetyFilter` (VFI) and its base class."""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from hri_gym.humans.prediction import Predictor
from hri_gym.humans.skeleton import REGIONS
from hri_gym.safety.reasons import reason_code
from hri_gym.safety.tick import ControlTick, TickController
from hri_gym.safety.vfi import FilterConfig, VFIController


class ActionFilterWrapper(gym.Wrapper):
    """Runs ``controller`` at every control tick of an hri-gym env (not once per policy step)
    and reports what it did in ``info["safety_filter"]``.

    The VFI :class:`SafetyFilter` and the classic baselines in ``baselines/`` (potential field,
    speed and separation monitoring, no filter) share this class, so a benchmark swaps one
    for another without touching its loop. ``info["safety_filter"]`` holds: ``status`` (``"ok"``
    or ``"stopped"`` at the step's last tick), ``reason`` (why it stopped), ``stopped_ticks``
    and ``ticks``, ``reasons`` (every stop reason seen in the step), ``margin`` (region ->
    smallest ``distance - d_safe`` in the step, m, as the controller saw it), ``solve_time_mean``
    and ``solve_time_max`` (s), ``relaxed_ticks`` and ``slack_max`` (ticks sent from the
    relaxed problem, and its largest row violation in the step, m/s), plus the last tick's
    :meth:`~hri_gym.safety.tick.TickReport.summary` (``status`` ``"ok"``, ``"relaxed"`` or
    ``"stopped"``, ``reason``, ``slack``, ``conflict``, ...).
    """

    def __init__(self, env: gym.Env, controller: TickController) -> None:
        super().__init__(env)
        base: Any = env.unwrapped  # an HRIEnv or a stand-in with its control-tick hook
        if not hasattr(base, "set_tick_controller"):
            raise ValueError(
                f"{type(self).__name__} wraps hri_gym environments; {type(base).__name__} has no control-tick hook"
            )
        self.controller = controller
        base.set_tick_controller(self._tick)
        self._clear()

    def _clear(self) -> None:
        self._ticks = 0
        self._stopped = 0
        self._relaxed = 0
        self._slack_max = 0.0
        self._reasons: set[str] = set()
        self._margin = np.full(len(REGIONS), np.inf)
        self._solve_total = 0.0
        self._solve_max = 0.0

    def _tick(self, tick: ControlTick) -> np.ndarray:
        qd = self.controller(tick)
        report = self.controller.report
        self._ticks += 1
        if report.stopped:
            self._stopped += 1
            self._reasons.add(reason_code(report.reason))
        elif report.relaxed:
            self._relaxed += 1
            self._slack_max = max(self._slack_max, *report.slack.values(), 0.0)
        self._margin = np.fmin(self._margin, report.margin)
        self._solve_total += report.solve_time
        self._solve_max = max(self._solve_max, report.solve_time)
        return qd

    def _absorb(self, ticks: int, margin: np.ndarray, solve_total: float, solve_max: float) -> None:
        """Count ``ticks`` the controller ran compiled (none stopped or relaxed): their
        smallest margin per region (m) and their total and largest solve time (s)."""
        self._ticks += ticks
        self._margin = np.fmin(self._margin, margin)
        self._solve_total += solve_total
        self._solve_max = max(self._solve_max, solve_max)

    def _info(self) -> dict[str, Any]:
        return {
            **self.controller.report.summary(),
            "ticks": self._ticks,
            "stopped_ticks": self._stopped,
            "relaxed_ticks": self._relaxed,
            "slack_max": self._slack_max,
            "reasons": sorted(self._reasons),
            "margin": {
                r: m if math.isfinite(m) else math.nan for r, m in zip(REGIONS, self._margin.tolist(), strict=True)
            },
            "solve_time_mean": self._solve_total / max(self._ticks, 1),
            "solve_time_max": self._solve_max,
        }

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.controller.reset()
        self._clear()
        obs, info = self.env.reset(**kwargs)
        info["safety_filter"] = self._info()
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        self._clear()
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["safety_filter"] = self._info()
        return obs, float(reward), terminated, truncated, info

    def close(self) -> None:
        base: Any = self.env.unwrapped
        base.set_tick_controller(None)
        super().close()


class SafetyFilter(ActionFilterWrapper):
    """Wraps ``hri_gym/StaticTarget-v0`` or ``hri_gym/PickPlace-v0`` so that every control tick
    (1 kHz by default, not once per policy step) sends the closest safe joint velocity to what
    the policy asked for (thesis chapter 5). The policy proposes, the filter disposes.

    Each step's ``info["safety_filter"]`` holds what :class:`ActionFilterWrapper` reports, plus
    ``n_rows`` and ``active_rows`` (VFI rows in the QP and those at their bound); ``margin`` is
    as the filter saw the person: camera view and predictions.

    Args:
        env: the environment (any wrapper of an :class:`~hri_gym.envs.base.HRIEnv`).
        predictor: forecasts the person (zero-velocity, constant-velocity, or the VAE); None
            uses the current pose only.
        d_safe: safe distance per region (m); default the env's own.
        k_sigma, eta_d, jacobians, entities, use_zeta: see :class:`FilterConfig`. The old
            keyword ``zeta`` is still accepted for ``use_zeta``, with a ``DeprecationWarning``.
        compiled_tick: run the filter's ticks inside the env's fused loop
            (:class:`~hri_gym.safety.compiled.CompiledTick`: the same commands to rounding,
            several times faster; the Python tick still runs every tick it cannot decide).
            None (default): where this filter's settings allow it
            (:func:`~hri_gym.safety.compiled.unsupported` says why not); True: required
            (ValueError with the reason where they do not); False: the Python tick only.
        **options: any other :class:`FilterConfig` field, e.g. ``on_infeasible="stop"`` (the
            thesis's behaviour when the QP has no solution; default ``"relax"``) or
            ``solver="daqp"``.
    """

    def __init__(
        self,
        env: gym.Env,
        predictor: Predictor | None = None,
        d_safe: Mapping[str, float] | None = None,
        k_sigma: float = 0.0,
        eta_d: float = 1.0,
        jacobians: int = 3,
        entities: tuple[str, ...] = ("ee",),
        use_zeta: bool = False,
        compiled_tick: bool | None = None,
        **options: Any,
    ) -> None:
        if "zeta" in options:
            warnings.warn(
                "SafetyFilter(zeta=...) is now use_zeta=... (FilterConfig's name)",
                DeprecationWarning,
                stacklevel=2,
            )
            use_zeta = bool(options.pop("zeta"))
        base: Any = env.unwrapped
        if not hasattr(base, "set_tick_controller"):
            raise ValueError(
                f"SafetyFilter wraps hri_gym environments; {type(base).__name__} has no control-tick hook"
            )
        config = FilterConfig(
            d_safe={**base.d_safe, **(d_safe or {})},
            k_sigma=k_sigma,
            eta_d=eta_d,
            jacobians=jacobians,
            entities=tuple(entities),
            use_zeta=use_zeta,
            **options,
        )
        self.filter = VFIController(base.robot, config, predictor, dt=base.control_dt)
        super().__init__(env, self.filter)
        if compiled_tick is not False:
            from hri_gym.safety.compiled import CompiledTick, unsupported

            # An env with a fused loop has the hook's compiled slot (a stand-in may not).
            why = unsupported(self.filter) if hasattr(base, "compiled_tick") else "the env has no fused loop"
            if compiled_tick or not why:
                if why:
                    raise ValueError(f"compiled_tick=True: {why}")
                base.set_tick_controller(self._tick, CompiledTick(self.filter, self._absorb))

    @property
    def config(self) -> FilterConfig:
        return self.filter.config
