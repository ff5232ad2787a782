"""The DQ Robotics side-by-side benchmark (issue 3) agrees with our filter on a few ticks."""

import numpy as np
import pytest

pytest.importorskip("dqrobotics", reason="optional benchmark dependency: pip install --pre dqrobotics")

from benchmarks import bench_filter_dqrobotics as bench
from hri_gym.geometry import PLANE, POINT, SEGMENT
from hri_gym.humans.prediction import ConstantVelocityPredictor
from hri_gym.humans.scripted import ScriptedHuman
from hri_gym.humans.skeleton import REGIONS, TORSO_TRIANGLE, HumanPose
from hri_gym.robot.model import RobotModel
from hri_gym.safety import FilterConfig, QPSolver, VFIController


@pytest.mark.parametrize(("name", "entities", "objective", "cartesian"), bench.CASES)
def test_side_by_side_agrees(name, entities, objective, cartesian):
    res = bench.run_case(entities, ticks=20, objective=objective, cartesian=cartesian, warmup=5, name=name)
    assert res.disagree == 0
    assert res.failed == 0
    assert res.active_ticks > 0  # the human rows shape the solution
    assert res.max_dp < 1e-9  # DQ's Panda, rebased and with our "ee" effector, is our Panda
    assert res.max_dg < 1e-9 and res.max_dh < 1e-9
    assert res.max_dqd <= bench.TOLERANCE
    assert bench.verdict(res)
    assert res.cases[[POINT, SEGMENT]].sum() == len(entities) * len(REGIONS) * 25


def test_plane_row_matches():
    """A chest straight in front of the hand: the torso row is DQ's point-to-plane row."""
    robot = RobotModel.panda()
    config = FilterConfig(k_sigma=0.2, entities=("ee", "joint6", "joint5"))
    filt = VFIController(robot, config, ConstantVelocityPredictor(sigma_rate=0.1))
    q = np.array(robot.q_home)
    p = robot.frame_position("ee", q)
    positions = ScriptedHuman("approach_stay_leave", seed=0, floor_z=-0.8).observe(5.0).positions
    a, b, c = positions[list(TORSO_TRIANGLE)]
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal)
    middle = (a + b + c) / 3.0
    person = bench.PersonModel(np.array([config.d_safe[r] for r in REGIONS]), config.k_sigma)
    person.see(HumanPose(positions + (p - 0.7 * normal - middle), time=0.0))  # ee 0.7 m out
    dq = bench.DQProblemBuilder(filt)
    _, full = filt.bounds(q, np.zeros(7))
    qd_nominal = np.full(7, 0.1)
    ours = filt.build_problem(filt.prepare(q, np.zeros(7), qd_nominal, None, person.obstacle))
    theirs, _ = dq.build_problem(q, qd_nominal, None, full, person)
    assert dq.cases[PLANE] >= 1
    np.testing.assert_allclose(theirs.G, ours.G, atol=1e-12)
    np.testing.assert_allclose(theirs.h, ours.h, atol=1e-12)
    x_ours, x_dq = QPSolver().solve(ours), QPSolver().solve(theirs)
    assert x_ours.found and x_dq.found
    np.testing.assert_allclose(x_dq.x, x_ours.x, atol=bench.TOLERANCE)
