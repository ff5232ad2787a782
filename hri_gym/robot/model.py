"""The Franka Panda model: its MJCF, its limits and fast Pinocchio kinematics from that same file."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from types import MappingProxyType
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt
import pinocchio as pin

from hri_gym.validation import all_finite

PANDA_XML: Path = Path(str(files("hri_gym.robot").joinpath("panda.xml")))
"""Path of the Panda MJCF shipped inside the package (robot only: no floor, lights or cameras)."""

ARM_JOINT_NAMES: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
"""Names of the 7 arm hinge joints in the MJCF, base to wrist (MuJoCo qpos[:7], qvel[:7])."""

ARM_ACTUATOR_NAMES: tuple[str, ...] = tuple(f"act_joint{i}" for i in range(1, 8))
"""Names of the 7 joint velocity actuators (ctrl in rad/s)."""

GRIPPER_ACTUATOR_NAME = "act_gripper"
"""Position actuator of the gripper: ctrl = each finger's travel in m (0 .. 0.04)."""

QDD_MAX: np.ndarray = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
"""Franka's published joint acceleration limits in rad/s^2, shape (7,): the MJCF cannot hold them."""
QDD_MAX.setflags(write=False)

Q_HOME: np.ndarray = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
"""A comfortable ready pose in rad, shape (7,): hand pointing down about 0.3 m in front of the base."""
Q_HOME.setflags(write=False)

FRAME_SITES: Mapping[str, str] = MappingProxyType(
    {
        "ee": "ee_site",
        "hand": "hand_site",
        "joint5": "joint5_site",
        "joint6": "joint6_site",
        "joint7": "joint7_site",
    }
)
"""Frame names accepted by RobotModel and the MJCF sites they stand for.

"ee" is the TCP between the fingertips (0.1034 m beyond the flange), "hand" the flange, and
"jointN" the origin of Franka's DH frame N (a point on the axis of joint N).
"""


def _readonly(a: npt.ArrayLike) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def add_site_frames(model: pin.Model, mj_model: mujoco.MjModel, sites: tuple[str, ...]) -> None:
    """Add to ``model`` an operational frame for each MJCF site it lacks, in place.

    Pinocchio 3.x/4.x's MJCF parser already turns sites into OP_FRAMEs of the same name; for a
    parser that does not, the frame is made from MuJoCo's compiled site placement in its body
    (``site_pos``, ``site_quat``) composed with the placement of that body's Pinocchio frame.
    """
    for site in sites:
        if model.existFrame(site):
            continue
        sid = mj_model.site(site).id
        body = mj_model.body(mj_model.site_bodyid[sid]).name
        body_fid = model.getFrameId(body)
        parent = model.frames[body_fid]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, mj_model.site_quat[sid])
        in_body = pin.SE3(rot.reshape(3, 3), mj_model.site_pos[sid].copy())
        model.addFrame(
            pin.Frame(
                site,
                parent.parentJoint,
                body_fid,
                parent.placement * in_body,
                pin.FrameType.OP_FRAME,
            )
        )


@dataclass(frozen=True, eq=False)
class RobotLimits:
    """Joint limits of the arm, each a read-only array of shape (7,), base to wrist.

    Attributes:
        q_min, q_max: position range in rad (the MJCF joints' ``range``).
        qd_max: velocity limit in rad/s, symmetric (the velocity actuators' ``ctrlrange``).
        qdd_max: acceleration limit in rad/s^2, symmetric (``QDD_MAX``, not in the MJCF).
        tau_max: torque limit in N m, symmetric (the velocity actuators' ``forcerange``).
    """

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    tau_max: np.ndarray

    def __post_init__(self) -> None:
        for name in ("q_min", "q_max", "qd_max", "qdd_max", "tau_max"):
            value = _readonly(getattr(self, name))
            if value.shape != (7,):
                raise ValueError(f"RobotLimits.{name} must have shape (7,), got {value.shape}")
            object.__setattr__(self, name, value)
        if np.any(self.q_min >= self.q_max):
            raise ValueError("RobotLimits: q_min must be below q_max on every joint")
        for name in ("qd_max", "qdd_max", "tau_max"):
            if np.any(getattr(self, name) <= 0):
                raise ValueError(f"RobotLimits.{name} must be positive")

    @classmethod
    def from_mujoco(cls, model: mujoco.MjModel, qdd_max: npt.ArrayLike = QDD_MAX) -> RobotLimits:
        """Read the limits from a compiled MuJoCo model holding the Panda.

        Position ranges come from the joints ``joint1..7``, velocity and torque limits from the
        upper bounds of ``ctrlrange`` and ``forcerange`` of ``act_joint1..7``.
        """
        q_min, q_max, qd_max, tau_max = [], [], [], []
        for joint, act in zip(ARM_JOINT_NAMES, ARM_ACTUATOR_NAMES, strict=True):
            lo, hi = model.joint(joint).range
            q_min.append(lo)
            q_max.append(hi)
            qd_max.append(model.actuator(act).ctrlrange[1])
            tau_max.append(model.actuator(act).forcerange[1])
        return cls(
            q_min=np.array(q_min),
            q_max=np.array(q_max),
            qd_max=np.array(qd_max),
            qdd_max=np.asarray(qdd_max, dtype=float),
            tau_max=np.array(tau_max),
        )


class RobotModel:
    """Kinematics of the Panda arm: MuJoCo and Pinocchio models compiled from one MJCF.

    The Pinocchio model is ``pinocchio.buildModelFromMJCF`` of the file, reduced to the 7 arm
    joints (the fingers are locked; no named frame depends on them). The frames ``frame_names``
    are the MJCF sites (``FRAME_SITES``), which Pinocchio parses as operational frames; frames
    missing from the parse are added from MuJoCo's site placements, so MuJoCo and Pinocchio
    agree by construction.

    The kinematic state is cached: ``forward(q)`` computes it once (and skips the work when
    ``q`` equals the last configuration), and the ``frame_*`` queries read it (or call
    ``forward`` first when given ``q``). ``pin_data`` belongs to this object: running other
    Pinocchio algorithms on it would desynchronise the cache. One instance is not thread-safe.

    Attributes:
        n_joints: 7.
        limits: the arm's ``RobotLimits``.
        q_home: ready pose in rad, read-only, shape (7,).
        frame_names: the accepted frame names, ("ee", "hand", "joint5", "joint6", "joint7").
        xml_path: the MJCF file the model came from.
        mj_model: the robot alone compiled by MuJoCo (for site placements, limits, rendering).
        pin_model, pin_data: the reduced Pinocchio model (nq = nv = 7) and its data.
    """

    n_joints: int = 7

    def __init__(self, xml_path: str | Path = PANDA_XML, q_home: npt.ArrayLike = Q_HOME) -> None:
        """Load the MJCF at ``xml_path`` into MuJoCo and Pinocchio; ``q_home`` in rad, (7,)."""
        self.xml_path = Path(xml_path)
        self.mj_model = mujoco.MjModel.from_xml_path(str(self.xml_path))
        self.limits = RobotLimits.from_mujoco(self.mj_model)
        self.frame_names: tuple[str, ...] = tuple(FRAME_SITES)

        full = pin.buildModelFromMJCF(str(self.xml_path))
        self._check_joint_order(full)
        self.pin_model = self._reduce(full)
        add_site_frames(self.pin_model, self.mj_model, tuple(FRAME_SITES.values()))
        self.pin_data = self.pin_model.createData()
        self._frame_ids: dict[str, int] = {
            name: self.pin_model.getFrameId(site) for name, site in FRAME_SITES.items()
        }
        self._bind_placements()
        self._lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

        self.q_home = self._validated(q_home, "q_home").copy()
        self.q_home.setflags(write=False)
        self._q = np.full(self.n_joints, np.nan)
        self._q_key = b""
        self.forward(self.q_home)

    @classmethod
    def panda(cls) -> RobotModel:
        """The project's Panda (``PANDA_XML``) with ``Q_HOME`` as ready pose."""
        return cls(PANDA_XML, Q_HOME)

    # ------------------------------------------------------------------ construction helpers

    def _check_joint_order(self, full: pin.Model) -> None:
        names = [full.names[j] for j in range(1, full.njoints)]
        if tuple(names[: self.n_joints]) != ARM_JOINT_NAMES:
            raise ValueError(
                f"{self.xml_path}: expected arm joints {ARM_JOINT_NAMES} first, got {names}"
            )
        for j in range(1, self.n_joints + 1):
            if full.joints[j].nq != 1 or full.joints[j].idx_q != j - 1:
                raise ValueError(f"{self.xml_path}: joint {full.names[j]} is not a 1-dof hinge")

    def _reduce(self, full: pin.Model) -> pin.Model:
        lock = [j for j in range(1, full.njoints) if full.names[j] not in ARM_JOINT_NAMES]
        if not lock:
            return full
        q_ref = pin.neutral(full)
        return pin.buildReducedModel(full, lock, q_ref)

    # ------------------------------------------------------------------ validation

    def _shaped(self, q: npt.ArrayLike, what: str) -> np.ndarray:
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.n_joints,):
            raise ValueError(f"{what} must have shape ({self.n_joints},), got {arr.shape}")
        return arr

    def _check_finite(self, arr: np.ndarray, what: str) -> None:
        if not all_finite(arr):
            raise ValueError(f"{what} must be finite, got {arr}")

    def _validated(self, q: npt.ArrayLike, what: str = "q") -> np.ndarray:
        arr = self._shaped(q, what)
        self._check_finite(arr, what)
        return arr

    def _unknown_frame(self, name: object) -> ValueError:
        return ValueError(
            f"unknown robot frame {name!r}; valid names: {', '.join(self.frame_names)}, or any "
            "body or joint of the MJCF (e.g. 'panda_link4')"
        )

    def _bind_placements(self) -> None:
        # Placements held once (references into pin_data, updated in place by Pinocchio):
        # reading them is several times cheaper than indexing pin_data.oMf at each call.
        self._placements = {name: self.pin_data.oMf[fid] for name, fid in self._frame_ids.items()}

    def __setstate__(self, state: dict[str, Any]) -> None:
        # A copy or an unpickled model has its own pin_data: its placements must be references
        # into it, not copies of the original's (which would stay at the copy's moment).
        self.__dict__.update(state)
        self._bind_placements()

    def _register(self, name: object) -> None:
        # Any other frame Pinocchio parsed from the MJCF (bodies, joints) is accepted by name.
        if not isinstance(name, str) or not self.pin_model.existFrame(name):
            raise self._unknown_frame(name)
        fid = self.pin_model.getFrameId(name)
        self._frame_ids[name] = fid
        self._placements[name] = self.pin_data.oMf[fid]

    def has_frame(self, name: str) -> bool:
        """True for the named frames and for any body or joint frame of the model."""
        return name in self._frame_ids or (isinstance(name, str) and self.pin_model.existFrame(name))

    def _frame_id(self, name: str) -> int:
        if name not in self._frame_ids:
            self._register(name)
        return self._frame_ids[name]

    def _placement(self, name: str) -> pin.SE3:
        if name not in self._placements:
            self._register(name)
        return self._placements[name]

    # ------------------------------------------------------------------ kinematics

    @property
    def q(self) -> np.ndarray:
        """Configuration of the last ``forward`` call in rad, shape (7,) (a copy)."""
        return self._q.copy()

    def forward(self, q: npt.ArrayLike) -> None:
        """Compute placements and Jacobians of all frames at ``q`` (rad, shape (7,)), once.

        Raises ValueError for a wrong shape or non-finite values.
        """
        qa = self._shaped(q, "q")
        key = qa.tobytes()
        if key == self._q_key:  # same configuration as last time: nothing to recompute
            return
        self._check_finite(qa, "q")
        pin.computeJointJacobians(self.pin_model, self.pin_data, qa)
        pin.updateFramePlacements(self.pin_model, self.pin_data)
        self._q = qa.copy()
        self._q_key = key

    def frame_position(self, name: str, q: npt.ArrayLike | None = None) -> np.ndarray:
        """World position of frame ``name`` in m, shape (3,).

        ``q`` (rad, (7,)) updates the kinematics first; None reads the last ``forward``.
        """
        placement = self._placement(name)
        if q is not None:
            self.forward(q)
        return placement.translation.copy()

    def frame_rotation(self, name: str, q: npt.ArrayLike | None = None) -> np.ndarray:
        """Rotation of frame ``name`` in the world frame, shape (3, 3) (columns = frame axes)."""
        placement = self._placement(name)
        if q is not None:
            self.forward(q)
        return placement.rotation.copy()

    def frame_jacobian(self, name: str, q: npt.ArrayLike | None = None) -> np.ndarray:
        """Translation Jacobian of frame ``name``, shape (3, 7), m/rad.

        Maps joint velocities to the frame origin's linear velocity in world axes
        (Pinocchio's LOCAL_WORLD_ALIGNED): ``v = J @ qdot``. A new array at each call.
        ``q`` (rad, (7,)) updates the kinematics first; None reads the last ``forward``.
        """
        fid = self._frame_id(name)
        if q is not None:
            self.forward(q)
        return pin.getFrameJacobian(self.pin_model, self.pin_data, fid, self._lwa)[:3]

    def frames_into(
        self, q: npt.ArrayLike, names: tuple[str, ...], positions: np.ndarray, jacobians: np.ndarray,
    ) -> None:
        """:meth:`forward` at ``q``, then each named frame's :meth:`frame_position` into
        ``positions[i]`` ``(E, 3)`` (m) and :meth:`frame_jacobian` into ``jacobians[i]``
        ``(E, 3, 7)`` (m/rad): the same numbers, without a new array per frame (a safety
        controller reads them every control tick)."""
        self.forward(q)
        model, data, lwa = self.pin_model, self.pin_data, self._lwa
        for i, name in enumerate(names):
            fid = self._frame_id(name)
            positions[i] = self._placements[name].translation
            jacobians[i] = pin.getFrameJacobian(model, data, fid, lwa)[:3]

    def ee_position(self, q: npt.ArrayLike | None = None) -> np.ndarray:
        """World position of the TCP (``ee_site``) in m, shape (3,)."""
        return self.frame_position("ee", q)
