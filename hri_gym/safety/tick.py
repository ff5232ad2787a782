"""What passes between an env's control loop and a safety controller at each control tick.

The env fills one :class:`ControlTick` per tick and calls its tick controller (a
:class:`TickController`: the controllers in hri_gym and ``baselines/``, which also leave a
:class:`TickReport` of what they did; the env itself only calls it).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from hri_gym.constants import N_ARM
from hri_gym.humans.skeleton import REGIONS, HumanPose
from hri_gym.safety import reasons


class ControlTick:
    """What a tick controller sees at one control tick (one object, refreshed every tick).

    Attributes:
        time: simulation time in seconds.
        dt: control period in seconds.
        q: ``(7,)`` joint positions (rad).
        qd: ``(7,)`` measured joint velocities (rad/s).
        qd_nominal: ``(7,)`` the policy's joint velocity for this tick (rad/s), before limits.
        v_nominal: ``(3,)`` the policy's end-effector velocity (m/s), or None in joint mode.
        qd_previous: ``(7,)`` the joint velocity commanded at the previous tick (rad/s).
        human: the latest camera frame of the person (never the true pose).
    """

    __slots__ = ("dt", "human", "q", "qd", "qd_nominal", "qd_previous", "time", "v_nominal")

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.time = 0.0
        self.q = np.zeros(N_ARM)
        self.qd = np.zeros(N_ARM)
        self.qd_nominal = np.zeros(N_ARM)
        self.qd_previous = np.zeros(N_ARM)
        self.v_nominal: np.ndarray | None = None
        self.human: HumanPose | None = None


class TickReport:
    """What a controller did at the last control tick (one object, refreshed every tick).

    Attributes:
        stopped: the stop command was sent instead of a solution.
        relaxed: the hard problem was infeasible and the relaxed one's solution was sent.
        reason: why it stopped or relaxed ("" otherwise); starts with a constant of
            :mod:`hri_gym.safety.reasons`.
        n_rows: inequality rows in the QP; active_rows: those holding with equality.
        margin: ``(3,)`` most critical ``distance - d_safe`` per region over the entities (m);
            NaN for a region that is off or was not evaluated.
        solve_time: seconds spent in the QP solver (0 when not solved).
        solver_status: the backend's status of the hard solve ("" when not solved).
        slack: ``{row name: m/s}`` how far the relaxed command breaks each row it breaks
            (empty unless the hard problem was infeasible).
        conflict: what made the hard problem infeasible (empty otherwise): ``rows``, each a
            dict with the row's name, entity, region, predicted frame and slack (m/s), and
            ``limits``, the joint bounds the relaxed command sits on (e.g.
            ``"joint2 upper (acceleration)"``).
    """

    __slots__ = (
        "active_rows", "conflict", "margin", "n_rows", "reason", "relaxed", "slack", "solve_time",
        "solver_status", "stopped",
    )

    def __init__(self) -> None:
        self.margin = np.full(len(REGIONS), np.nan)
        self.slack: dict[str, float] = {}
        self.conflict: dict[str, Any] = {}
        self.clear()

    def clear(self) -> None:
        """Back to "nothing done yet" at the start of a tick."""
        self.stopped = False
        self.relaxed = False
        self.reason = ""
        self.n_rows = 0
        self.active_rows = 0
        self.margin[:] = np.nan
        self.solve_time = 0.0
        self.solver_status = ""
        # Replaced, never mutated, by the controllers: a new dict only after a tick that filled
        # one (this runs at every tick).
        if self.slack:
            self.slack = {}
        if self.conflict:
            self.conflict = {}

    @property
    def status(self) -> str:
        """``"ok"``, ``"relaxed"`` or ``"stopped"``."""
        if self.stopped:
            return reasons.STOPPED
        return reasons.RELAXED if self.relaxed else reasons.OK

    def summary(self) -> dict[str, Any]:
        """The report as plain values (what ``info["safety_filter"]`` carries of the last tick)."""
        return {
            "status": self.status,
            "reason": self.reason,
            "n_rows": self.n_rows,
            "active_rows": self.active_rows,
            "margin": dict(zip(REGIONS, self.margin.tolist(), strict=True)),
            "solve_time": self.solve_time,
            "slack": dict(self.slack),
            "conflict": dict(self.conflict),
        }


class TickController(Protocol):
    """What :class:`~hri_gym.safety.ActionFilterWrapper` runs: a callable on each control tick.

    ``__call__(tick)`` returns the joint velocity to command (rad/s, ``(7,)``) and never
    raises; ``reset()`` forgets the episode; ``report`` is the last tick's :class:`TickReport`.
    """

    report: TickReport

    def __call__(self, tick: ControlTick) -> np.ndarray: ...

    def reset(self) -> None: ...


#: The per-tick controller's name before issue 17 (the env's hook type).
ActionFilter = TickController
