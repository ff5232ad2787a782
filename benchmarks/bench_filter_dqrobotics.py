"""One safety-filter tick built twice: with our rows and with DQ Robotics' distance Jacobians.

Run: ``python benchmarks/bench_filter_dqrobotics.py [--ticks 2000]`` (needs the optional
``dqrobotics`` package: ``pip install --pre dqrobotics``).

Issue 3: side by side in one run, the same QP built (a) by :meth:`VFIController.build_problem`
(Pinocchio kinematics, rows from :class:`~hri_gym.geometry.CriticalPoints`) and (b) from
``dqrobotics``: the robot's pose and translation Jacobian from
``FrankaEmikaPandaRobot.kinematics()`` and each row's distance and distance Jacobian from
``DQ_Geometry`` and ``DQ_Kinematics.point_to_{point,line,plane}_distance_jacobian``. Both
problems are solved by the filter's QP backend; the joint velocities must agree to 1e-6
(printed as PASS/FAIL, never asserted here), and the table gives each side's tick time
(``time.perf_counter``; ours: the controller's own ``prepare()`` then ``decide()``, i.e. bounds,
kinematics, query, rows, objective and solve; DQ's: its row building and the solve) and the
speed ratio ours/DQ (< 1: ours faster). The numbers below are from an earlier session (piqp
as the default, ours then built the problem with ``build_problem``); ``hri-gym bench perf``
has the current ones.

The scenario: a scripted person (``ScriptedHuman("approach_stay_leave", seed=0,
floor_z=-0.8)``) standing close to the robot (from t = 4.5 s, the end of the approach), the
current pose + 50 poses of ``ConstantVelocityPredictor(sigma_rate=0.1)`` refreshed at each
30 Hz camera frame (every 33-34 ticks at 1 kHz), ``K_sigma = 0.2``, three regions (0.4 / 0.5 /
0.6 m). Closed loop: a go-to-target policy drives the hand towards a point 0.45 m in front of
the chest (inside the torso zone), our solution is the command and the joints integrate it, so
the filter holds the robot on the zones' edge and human rows are active at every tick (point
and segment rows in every case, plane rows too with the thesis objective). Cases: entity "ee" with the joint-space nominal, "ee" with
the thesis's Cartesian objective (``J_t`` enters the cost), and "ee", "joint6", "joint5".
(From t = 4.0 s, as ``bench_filter.py`` starts, the forecast of the still-approaching person
runs into the robot and 15-20 % of the ticks are infeasible on both sides: stop ticks with
nothing to compare; ``--start 4.0`` shows them.)

How the DQ side is made the same problem:

* Frames: DQ's Panda has its base 0.0413 m along x (its reference and base frame
  ``1 + E 0.02065 i``) and its effector at the flange (``1 + E 0.0535 k``: 0.107 m along
  link 7's z). Its reference and base frames are set to the identity (our base is the world
  origin) and its effector to the flange composed with a further 0.1034 m along z: our "ee"
  (the TCP; the hand's -pi/4 turn about z does not move a point on z). "joint5" and "joint6"
  are the origins of DH frames 5 and 6: ``fkm(q, 4)`` and ``fkm(q, 5)`` (chains to the 5th and
  6th link; their Jacobians have 5 and 6 columns, padded with zeros to 7).
* Geometry is shared: the closest primitive is a question of geometry, not of Jacobians, so
  the DQ side asks the same :class:`~hri_gym.geometry.SkeletonObstacle` (at the DQ-computed
  robot points) which pose, region primitive and case are most critical. ``CriticalPoints``
  names the closest place and its case but not which segment it lies on, so for a segment case
  the benchmark finds that segment among the region's segments of that pose (the one whose
  closest point is the reported one); that look-up is a benchmark artefact and is left out of
  the DQ side's time (its median is printed).
* Rows: point case (a joint, a segment end, a triangle vertex): the workspace point is the
  closest place, ``D = DQ_Geometry.point_to_point_squared_distance``, ``J_D =
  point_to_point_distance_jacobian``. Segment case: DQ Robotics has no bounded segment for a
  point; a line is a Plücker line ``l + E (a x l)`` (unit direction ``l`` of the segment, ``a``
  one end), whose distance is the infinite line's, equal to the segment's because the closest
  point is interior (``point_to_line_squared_distance``, ``point_to_line_distance_jacobian``).
  Plane case (inside the torso triangle): the plane ``n + E <a, n>`` of the triangle's unit
  normal and a vertex, turned to face the robot point so that its signed distance
  (``point_to_plane_distance``) is our unsigned ``D = d``; ``J_D =
  point_to_plane_distance_jacobian``. ``D_safe`` is the interpolated safe distance of
  ``CriticalPoints`` (squared for the point and line rows). The residuals (``zeta``) are 0,
  the thesis's static-obstacle assumption that ``use_zeta=False`` reproduces, so they are not
  called.
* The floor rows use DQ's z row of the translation Jacobian and its z; the objective, the joint
  bounds and the limiting of rows to what the bounds allow in one tick are those of
  ``build_problem``, with DQ's ``J_t``.

Measured on the development machine (2 shared CPU cores, Python 3.11, dqrobotics 26.4.0a7,
piqp 0.7), ``--ticks 2000``, us per tick, each number the median of 3 runs::

                    case rows | ours med  p99 | DQ med  p99 | ours/DQ med  p99
       ee, joint nominal    4 |      104  243 |    124  283 |        0.85 0.91
    ee, thesis objective    4 |      109  255 |    129  302 |        0.84 0.87
        ee+joint6+joint5   12 |      135  290 |    204  392 |        0.66 0.75

    max |qd_ours - qd_dq|: 3.5e-12, 1.3e-08, 1.2e-11 rad/s (PASS against 1e-6); rows agree
    to 6e-15, entity points to 2.4e-15 m.

The solves take the same time (same problem, same solver); the difference is in the row
building: DQ's kinematics (fkm + pose Jacobian + translation Jacobian, 7 us per entity against
Pinocchio's 2-3 us) and one Python round trip per row into DQ Robotics (primitive, distance,
distance Jacobian: about 5 us a row) against our vectorised rows.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hri_gym.constants import DEFAULT_D_SAFE, N_ARM
from hri_gym.geometry import PLANE, POINT, SEGMENT, TRIANGLE_EDGES, SkeletonObstacle
from hri_gym.humans.prediction import ConstantVelocityPredictor, PoseHistory
from hri_gym.humans.scripted import ScriptedHuman
from hri_gym.humans.skeleton import (
    REGION_HAS_TRIANGLE,
    REGION_SEGMENTS,
    REGIONS,
    SEGMENTS,
    TORSO_TRIANGLE,
    HumanPose,
)
from hri_gym.robot.model import RobotModel
from hri_gym.safety import (
    FilterConfig,
    FilterProblem,
    FloorConstraint,
    JointBounds,
    QPSolver,
    VFIController,
    stop_command,
)

TOLERANCE = 1e-6
#: Our "ee" (the TCP) lies this far beyond the flange along the flange's z (m), as in panda.xml.
EE_BEYOND_FLANGE = 0.1034
#: Our frame names -> the DQ chain: None = the whole chain with its effector, i = ``fkm(q, i)``.
DQ_LINKS: dict[str, int | None] = {"ee": None, "joint5": 4, "joint6": 5}
#: Per region, the bounded segments a segment case can lie on: skeleton segments, then (torso)
#: the triangle's edges, as (start joint, end joint).
REGION_EDGES: tuple[tuple[tuple[int, int], ...], ...] = tuple(
    tuple(SEGMENTS[s] for s in REGION_SEGMENTS[name])
    + (TRIANGLE_EDGES if REGION_HAS_TRIANGLE[name] else ())
    for name in REGIONS
)


class PersonModel:
    """The person as the filter sees it: the pose history, the prediction, the obstacle.

    The same steps as ``VFIController`` on a new camera frame (all joints valid in this scenario):
    push the frame, predict, stack the current and predicted poses with the safe-distance
    extra ``K_sigma * sigma`` (0 for the current pose). Keeps the poses, which the DQ side
    needs to build lines and planes.
    """

    def __init__(self, d_safe_region: np.ndarray, k_sigma: float, sigma_rate: float = 0.1) -> None:
        self.predictor = ConstantVelocityPredictor(sigma_rate=sigma_rate)
        self.history = PoseHistory(self.predictor.history_length)
        self.d_safe_region = np.asarray(d_safe_region, dtype=float)
        self.k_sigma = float(k_sigma)
        self.poses = np.empty((0, 9, 3))
        self.obstacle: SkeletonObstacle | None = None
        self.edge_a: list[np.ndarray] = []
        self.edge_b: list[np.ndarray] = []

    def see(self, frame: HumanPose) -> None:
        if not frame.valid.all():
            raise RuntimeError("the benchmark's scripted person lost a joint")
        self.history.push(frame)
        prediction = self.predictor.predict(self.history.array, self.history.mask, made_at=frame.time)
        self.poses = np.concatenate((frame.positions[None], prediction.mean))
        extra = np.concatenate((np.zeros((1, 9)), self.k_sigma * prediction.point_sigma))
        self.obstacle = SkeletonObstacle(self.poses, d_safe_region=self.d_safe_region, d_safe_joint=extra)
        # (P, S_r, 3) segment ends per region, for the look-up of a segment case.
        self.edge_a = [self.poses[:, [a for a, _ in edges]] for edges in REGION_EDGES]
        self.edge_b = [self.poses[:, [b for _, b in edges]] for edges in REGION_EDGES]

    def segment(self, region: int, pose: int, p: np.ndarray, closest: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """The segment of ``region`` in ``pose`` whose closest point to ``p`` is ``closest``:
        ``(start, end, mismatch)`` with ``mismatch`` the distance (m) between the two points."""
        a, b = self.edge_a[region][pose], self.edge_b[region][pose]
        ab = b - a
        t = np.clip(((p - a) * ab).sum(axis=1) / (ab * ab).sum(axis=1), 0.0, 1.0)
        gap = np.linalg.norm(a + t[:, None] * ab - closest, axis=1)
        k = int(np.argmin(gap))
        return a[k], b[k], float(gap[k])


class DQProblemBuilder:
    """The tick's QP of ``VFIController.build_problem``, with DQ Robotics' kinematics and rows."""

    def __init__(self, filt: VFIController) -> None:
        from dqrobotics import DQ, E_, cross, dot, k_, normalize, translation, vec3
        from dqrobotics.robot_modeling import DQ_Kinematics
        from dqrobotics.robots import FrankaEmikaPandaRobot
        from dqrobotics.utils import DQ_Geometry

        cfg = filt.config
        if cfg.use_zeta:
            raise ValueError("the DQ side reproduces the static-obstacle rows (use_zeta=False) only")
        unknown = [e for e in cfg.entities if e not in DQ_LINKS]
        if unknown:
            raise ValueError(f"no DQ Robotics frame for {unknown}; supported: {tuple(DQ_LINKS)}")
        self.filter = filt
        self.cfg = cfg
        robot = FrankaEmikaPandaRobot.kinematics()
        identity = DQ([1.0])
        robot.set_reference_frame(identity)  # drops the 0.0413 m base offset along x
        robot.set_base_frame(identity)
        robot.set_effector(robot.get_effector() * (1 + 0.5 * E_ * EE_BEYOND_FLANGE * k_))
        self.robot = robot
        self.DQ, self.E_ = DQ, E_
        self.K, self.G = DQ_Kinematics, DQ_Geometry
        self.cross, self.dot, self.normalize, self.translation, self.vec3 = cross, dot, normalize, translation, vec3
        names = list(cfg.entities) + ([] if "ee" in cfg.entities else ["ee"])
        self.names = names
        self.links = [DQ_LINKS[n] for n in names]
        self.ee = names.index("ee")
        self.jt4 = np.zeros((len(names), 4, N_ARM))  # vec4 translation Jacobians, zero-padded
        self.positions = np.zeros((len(names), 3))
        self.active = np.flatnonzero(filt.human_constraint.regions)
        self.eta_d = filt.human_constraint.eta_d
        self.floor = next(c for c in filt.constraints if isinstance(c, FloorConstraint))
        self.eye = np.eye(N_ARM)
        self.mismatch = 0.0  # largest look-up gap seen (m)
        self.cases = np.zeros(3, dtype=int)  # rows built per case: point, segment, plane
        self.limited = False  # the last problem had a row beyond what the joint box reaches

    def kinematics(self, q: np.ndarray) -> list[Any]:
        """Points and translation Jacobians of the entities (and "ee"); returns the DQ points."""
        robot, translation = self.robot, self.translation
        points = []
        for i, link in enumerate(self.links):
            if link is None:
                x = robot.fkm(q)
                jac = robot.pose_jacobian(q)
            else:
                x = robot.fkm(q, link)
                jac = robot.pose_jacobian(q, link)
            t = translation(x)
            jt = robot.translation_jacobian(jac, x)
            self.jt4[i, :, : jt.shape[1]] = jt
            self.positions[i] = self.vec3(t)
            points.append(t)
        return points

    def build_problem(
        self, q: np.ndarray, qd_nominal: np.ndarray, v_nominal: np.ndarray | None,
        full: JointBounds, person: PersonModel,
    ) -> tuple[FilterProblem, float]:
        """The QP, and the seconds spent in the segment look-up (not part of the DQ side)."""
        obstacle = person.obstacle
        assert obstacle is not None
        points = self.kinematics(q)
        n_e = len(self.cfg.entities)
        critical = obstacle.query(self.positions[:n_e])
        DQ, E_, K, G = self.DQ, self.E_, self.K, self.G
        lookup = 0.0
        g_rows: list[np.ndarray] = []
        h_rows: list[float] = []
        for e in range(n_e):
            t, jt = points[e], self.jt4[e]
            if self.cfg.jacobians == 1:
                regions = self.active[[np.nanargmin(critical.margin[e, self.active])]]
            else:
                regions = self.active
            for r in regions:
                case = critical.case[e, r]
                ds = float(critical.d_safe[e, r])
                pose = int(critical.pose[e, r])
                if case == POINT:
                    w = DQ(critical.closest[e, r])
                    dist = G.point_to_point_squared_distance(t, w)
                    jd = K.point_to_point_distance_jacobian(jt, t, w)
                    dist_safe = ds * ds
                elif case == SEGMENT:
                    t0 = time.perf_counter()
                    a, b, gap = person.segment(r, pose, self.positions[e], critical.closest[e, r])
                    lookup += time.perf_counter() - t0
                    self.mismatch = max(self.mismatch, gap)
                    la = DQ(a)
                    direction = self.normalize(DQ(b) - la)
                    line = direction + E_ * self.cross(la, direction)
                    dist = G.point_to_line_squared_distance(t, line)
                    jd = K.point_to_line_distance_jacobian(jt, t, line)
                    dist_safe = ds * ds
                elif case == PLANE:
                    verts = person.poses[pose, list(TORSO_TRIANGLE)]
                    ta, tb, tc = DQ(verts[0]), DQ(verts[1]), DQ(verts[2])
                    normal = self.normalize(self.cross(tb - ta, tc - ta))
                    plane = normal + E_ * self.dot(ta, normal)
                    dist = G.point_to_plane_distance(t, plane)
                    if dist < 0.0:  # face the robot: the signed distance is our d
                        plane = -plane
                        dist = -dist
                    jd = K.point_to_plane_distance_jacobian(jt, t, plane)
                    dist_safe = ds
                else:
                    raise RuntimeError(f"no primitive for entity {self.cfg.entities[e]!r}, region {REGIONS[r]}")
                self.cases[case] += 1
                g_rows.append(-jd[0])
                h_rows.append(self.eta_d * (dist - dist_safe))
        jz = self.jt4[:n_e, 3, :]
        g = np.vstack([*g_rows, -jz])
        h = np.concatenate((h_rows, self.floor.eta * (self.positions[:n_e, 2] - self.floor.height)))
        j_t = self.jt4[self.ee, 1:, :]
        lam = self.cfg.damping
        if self.cfg.objective == "thesis" and v_nominal is not None:
            w_cost = j_t.T @ j_t + lam * self.eye
            c = -2.0 * (j_t.T @ v_nominal)
        else:
            w_cost = (j_t.T @ j_t + lam * self.eye) if v_nominal is not None else self.eye
            c = -2.0 * (w_cost @ qd_nominal)
        if self.cfg.on_infeasible == "stop":  # as VFIController: rows cut to what the box reaches
            reachable = np.minimum(g * full.lower, g * full.upper).sum(axis=1)
            limited = h < reachable
            self.limited = bool(limited.any())
            h = np.where(limited, reachable + 1e-9, h)
        else:
            self.limited = bool((h < np.minimum(g * full.lower, g * full.upper).sum(axis=1)).any())
        return FilterProblem(P=2.0 * w_cost, c=c, G=g, h=h, lower=full.lower, upper=full.upper), lookup


@dataclass
class CaseResult:
    """Per-tick results of one case (times in microseconds, after warm-up)."""

    name: str
    rows: int
    ours_build: np.ndarray
    ours_solve: np.ndarray
    dq_build: np.ndarray
    dq_solve: np.ndarray
    lookup: np.ndarray  # the DQ side's segment look-up (not in dq_build)
    query: np.ndarray  # SkeletonObstacle.query alone (inside both sides' build)
    max_dqd: float  # max |qd_ours - qd_dq| over all ticks (rad/s)
    max_dg: float  # max |G_ours - G_dq| (row data)
    max_dh: float  # max |h_ours - h_dq|
    max_dp: float  # max |p_ours - p_dq| (m), entity points
    active_ticks: int  # ticks with at least one human row active
    limited_ticks: int  # ticks with a row asking for more than the joint bounds reach
    failed: int  # ticks where a solve failed (the robot got the stop command)
    disagree: int  # ticks where one side solved and the other did not
    cases: np.ndarray  # human rows built per case (point, segment, plane)
    lookup_gap: float  # largest segment look-up gap (m)
    ticks_total: int  # ticks run, warm-up included

    @property
    def ours(self) -> np.ndarray:
        return self.ours_build + self.ours_solve

    @property
    def dq(self) -> np.ndarray:
        return self.dq_build + self.dq_solve


def _chest_target(positions: np.ndarray, stand_off: float) -> np.ndarray:
    """A point ``stand_off`` (m) in front of the middle of the torso triangle, on the robot's side."""
    a, b, c = positions[list(TORSO_TRIANGLE)]
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal)
    middle = (a + b + c) / 3.0
    if normal @ -middle < 0.0:  # turn it towards the robot's base (the origin)
        normal = -normal
    return middle + stand_off * normal


def run_case(
    entities: tuple[str, ...], ticks: int, objective: str = "nominal", cartesian: bool = False,
    warmup: int = 100, name: str = "", start: float = 4.5, stand_off: float = 0.45,
    solver: str | None = None,
) -> CaseResult:
    """Build and solve ``warmup + ticks`` ticks both ways (alternating which side goes first).

    Closed loop: a go-to-target policy drives the hand towards a point ``stand_off`` in front
    of the person's chest (0.3 m/s at most), inside the torso's safe distance; the command sent
    is our solution (the stop command when a solve fails) and the joints integrate it, so the
    filter holds the robot on the edge of the zones with human rows active. Both sides solve
    with ``solver`` (the filter's default backend when None).
    """
    robot = RobotModel.panda()
    config = FilterConfig(
        d_safe=DEFAULT_D_SAFE, k_sigma=0.2, entities=entities,
        jacobians=3, objective=objective, **({} if solver is None else {"solver": solver}),
    )
    dt = 0.001
    filt = VFIController(robot, config, ConstantVelocityPredictor(sigma_rate=0.1), dt=dt)
    region_ds = np.array([config.d_safe[r] for r in REGIONS])
    person = PersonModel(region_ds, config.k_sigma)
    human = ScriptedHuman("approach_stay_leave", seed=0, floor_z=-0.8)
    dq = DQProblemBuilder(filt)
    solver_dq = QPSolver(config.solver)  # the filter's backend, on both sides
    policy_robot = RobotModel.panda()  # the policy's own model: ours must not find q cached
    q = np.array(robot.q_home)
    qd_previous = np.zeros(N_ARM)
    target = _chest_target(human.observe(start).positions, stand_off)
    n = ticks
    ours_b, ours_s, dq_b, dq_s, look, query = (np.empty(n) for _ in range(6))
    max_dqd = max_dg = max_dh = max_dp = 0.0
    active_ticks = limited_ticks = failed = disagree = 0
    frame: HumanPose | None = None
    perf = time.perf_counter
    human_rows = len(entities) * int(filt.human_constraint.regions.sum())
    for k in range(n + warmup):
        t = start + k * dt
        if frame is None or int(t * 30 + 1e-9) != int(frame.time * 30 + 1e-9):
            frame = human.observe(t)  # a new camera frame, as the env delivers them
            person.see(frame)
        obstacle = person.obstacle
        assert obstacle is not None
        # The policy (not timed): v = 1/s (target - p), at most 0.3 m/s; its joint-space
        # version through a damped pseudo-inverse.
        v = target - policy_robot.frame_position("ee", q)
        v *= min(1.0, 0.3 / max(float(np.linalg.norm(v)), 1e-12))
        jac = policy_robot.frame_jacobian("ee")
        qd_nominal = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(3), v)
        v_nominal = v if cartesian else None
        _, full = filt.bounds(q, qd_previous)
        for side in ((0, 1) if k % 2 == 0 else (1, 0)):
            if side == 0:  # the controller's own path: prepare() then decide()
                t0 = perf()
                state = filt.prepare(q, qd_previous, qd_nominal, v_nominal, obstacle)
                t1 = perf()
                qd_o = filt.decide(state)
                t2 = perf()
                tb_o, ts_o = t1 - t0, t2 - t1
                found_o = filt.report.status == "ok"  # solved, or the nominal passed unchanged
                prob_o = filt.build_problem(state)  # its rows, for the comparison (not timed)
            else:
                t0 = perf()
                prob_d, lookup = dq.build_problem(q, qd_nominal, v_nominal, full, person)
                t1 = perf()
                sol_d = solver_dq.solve(prob_d)
                t2 = perf()
                tb_d, ts_d, tl = t1 - t0 - lookup, t2 - t1, lookup
        limited_ticks += dq.limited
        if found_o != sol_d.found:
            disagree += 1
        if not (found_o and sol_d.found):
            failed += 1
            command = stop_command(full.lower, full.upper)
        else:
            command = np.minimum(np.maximum(qd_o, full.lower), full.upper)
            max_dqd = max(max_dqd, float(np.abs(qd_o - sol_d.x).max()))
            active = prob_o.active(qd_o)[:human_rows]
            active_ticks += bool(active.any())
        max_dg = max(max_dg, float(np.abs(prob_o.G - prob_d.G).max()))
        max_dh = max(max_dh, float(np.abs(prob_o.h - prob_d.h).max()))
        ours_p = np.array([robot.frame_position(e) for e in entities])
        max_dp = max(max_dp, float(np.abs(ours_p - dq.positions[: len(entities)]).max()))
        t0 = perf()
        obstacle.query(ours_p)  # the geometry both sides share, timed alone for the report
        tq = perf() - t0
        q = q + dt * command
        qd_previous = command
        if k >= warmup:
            i = k - warmup
            ours_b[i], ours_s[i], dq_b[i], dq_s[i], look[i], query[i] = tb_o, ts_o, tb_d, ts_d, tl, tq
    return CaseResult(
        name=name or "+".join(entities), rows=prob_o.G.shape[0],
        ours_build=ours_b * 1e6, ours_solve=ours_s * 1e6, dq_build=dq_b * 1e6, dq_solve=dq_s * 1e6,
        lookup=look * 1e6, query=query * 1e6, max_dqd=max_dqd, max_dg=max_dg, max_dh=max_dh, max_dp=max_dp,
        active_ticks=active_ticks, limited_ticks=limited_ticks, failed=failed, disagree=disagree, cases=dq.cases.copy(),
        lookup_gap=dq.mismatch, ticks_total=n + warmup,
    )


CASES: tuple[tuple[str, tuple[str, ...], str, bool], ...] = (
    ("ee, joint nominal", ("ee",), "nominal", False),
    ("ee, thesis objective", ("ee",), "thesis", True),
    ("ee+joint6+joint5", ("ee", "joint6", "joint5"), "nominal", False),
)


def verdict(res: CaseResult) -> bool:
    """PASS: both sides solved (or failed) at the same ticks and agree to ``TOLERANCE``."""
    return res.disagree == 0 and res.failed < res.ticks_total and res.max_dqd <= TOLERANCE


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=2000, help="timed ticks per case (after 100 warm-up)")
    parser.add_argument("--start", type=float, default=4.5, help="scenario time of the first tick (s)")
    parser.add_argument("--stand-off", type=float, default=0.45, help="target in front of the chest (m)")
    args = parser.parse_args()
    try:
        import dqrobotics  # noqa: F401
    except ImportError:
        raise SystemExit("this benchmark needs dqrobotics: pip install --pre dqrobotics") from None

    results = [
        run_case(ent, args.ticks, obj, cart, name=name, start=args.start, stand_off=args.stand_off)
        for name, ent, obj, cart in CASES
    ]
    print(f"{args.ticks} ticks per case after 100 warm-up; us per tick = row building + QP solve")
    print(f"{'case':>20} {'rows':>4} | {'ours med':>8} {'p99':>6} | {'DQ med':>6} {'p99':>6} | "
          f"{'ours/DQ med':>11} {'p99':>5} | {'build ours/DQ':>13} {'solve ours/DQ':>13} {'query':>5}")
    for res in results:
        o, d = res.ours, res.dq
        om, op, dm, dp = np.median(o), np.percentile(o, 99), np.median(d), np.percentile(d, 99)
        build = f"{np.median(res.ours_build):.1f}/{np.median(res.dq_build):.1f}"
        solve = f"{np.median(res.ours_solve):.1f}/{np.median(res.dq_solve):.1f}"
        print(f"{res.name:>20} {res.rows:>4} | {om:8.1f} {op:6.1f} | {dm:6.1f} {dp:6.1f} | "
              f"{om / dm:11.2f} {op / dp:5.2f} | {build:>13} {solve:>13} {np.median(res.query):5.1f}")
    print("ours/DQ: speed ratio of tick times (below 1: ours faster); build, solve: medians (us);")
    print("query: SkeletonObstacle.query alone (us), the shared geometry inside both builds")
    print()
    print(f"{'case':>20} | {'max|dqd|':>8} {'max|dG|':>7} {'max|dh|':>7} {'max|dp|':>7} | "
          f"{'active':>6} {'stop':>4} {'differ':>6} | {'point/seg/plane':>16} | {'look-up':>7} {'gap m':>7} | verdict")
    for res in results:
        cases = "/".join(str(c) for c in res.cases)
        print(f"{res.name:>20} | {res.max_dqd:8.1e} {res.max_dg:7.1e} {res.max_dh:7.1e} {res.max_dp:7.1e} | "
              f"{res.active_ticks:6d} {res.failed:4d} {res.disagree:6d} | {cases:>16} | "
              f"{np.median(res.lookup):7.1f} {res.lookup_gap:7.1e} | "
              f"{'PASS' if verdict(res) else 'FAIL'} (|qd_ours - qd_dq| <= {TOLERANCE:g})")
    print("max|dqd|: joint velocities (rad/s); dG, dh: the QP rows; dp: entity points (m); over all")
    print("ticks incl. warm-up. active: ticks with a human row active; stop: ticks a solve failed on")
    print("both sides (stop command, not compared); differ: ticks only one side solved. point/seg/plane:")
    print("human rows of each case; look-up: the DQ side's segment look-up (us, not in its time), gap:")
    print("its largest closest-point mismatch (m).")


if __name__ == "__main__":
    main()
