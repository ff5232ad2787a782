"""Why a safety controller did not send its normal command: every reason in one place.

A tick ends in one of three states (``info["safety_filter"]["status"]``):

* ``"ok"``: the command met every constraint;
* ``"relaxed"``: the hard problem had no solution, so the human-distance and floor rows were
  relaxed (the robot's own limits stayed hard) and the command minimises their worst violation;
  ``reason`` is :data:`QP_INFEASIBLE` with the worst row;
* ``"stopped"``: the stop command was sent; ``reason`` starts with one of the constants below,
  possibly followed by ``": detail"``.
"""

from __future__ import annotations

# -- the states of a tick ------------------------------------------------------------------
OK = "ok"
RELAXED = "relaxed"
STOPPED = "stopped"

# -- perception that cannot be trusted (hri_gym.safety.frames, hri_gym.safety.person) -------
CAMERA_COVERED = "camera_covered"
NO_HUMAN_DATA = "no_human_data"
HUMAN_JOINTS_MISSING = "human_joints_missing"
HUMAN_STALE = "human_stale"
HUMAN_IMPLAUSIBLE = "human_implausible"
PREDICTOR_FAILED = "predictor_failed"
PREDICTION_STALE = "prediction_stale"

# -- the robot and the policy (hri_gym.safety.guard) ----------------------------------------
ROBOT_STATE_NOT_FINITE = "robot_state_not_finite"
ROBOT_OUT_OF_LIMITS = "robot_out_of_limits"
NOMINAL_NOT_FINITE = "nominal_not_finite"
FILTER_ERROR = "filter_error"

# -- the QP (hri_gym.safety.vfi) --------------------------------------------------------------
QP_INFEASIBLE = "qp_infeasible"
SOLVER_TIMEOUT = "solver_timeout"
SOLVER_FAILED = "solver_failed"

# -- baselines -----------------------------------------------------------------------------
PROTECTIVE_STOP = "protective_stop"


def reason_code(reason: str) -> str:
    """The constant a reason starts with (``"human_stale: last frame 0.3 s old"`` ->
    ``"human_stale"``)."""
    return reason.split(":", 1)[0]
