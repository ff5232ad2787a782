"""The MuJoCo scene: the Panda, the floor, the person's kinematic body, and the task props."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from hri_gym.envs import kernels, native
from hri_gym.humans.skeleton import (
    HEAD,
    L_HAND,
    L_SHOULDER,
    N_JOINTS,
    NECK,
    R_HAND,
    R_SHOULDER,
    SEGMENTS,
    TORSO,
)
from hri_gym.robot.model import PANDA_XML

HUMAN_PREFIX = "human_"
# Collision bits (see panda.xml): the robot's geoms have contype 3, so a geom with contype 0 and
# conaffinity 2 touches the robot only. The person therefore collides with the robot (contacts
# are reported) but not with the floor, the props or themselves.
HUMAN_CONTYPE = 0
HUMAN_CONAFFINITY = 2

SEGMENT_RADII = (0.045, 0.05, 0.05, 0.045, 0.04, 0.045, 0.04)  # neck, shoulders, arms (m)
HEAD_RADIUS = 0.1
HAND_RADIUS = 0.045
TORSO_HALF_DEPTH = 0.1
_MIN_HALF = 1e-4

HUMAN_RGBA = (0.85, 0.62, 0.45, 1.0)
TARGET_RGBA = (0.1, 0.8, 0.2, 0.5)


class HumanBody:
    """The person's body in the scene, posed from a 9-point skeleton every control tick.

    Parts, each a mocap body with one geom: a capsule per skeleton segment (thesis 5.2.1), a head
    sphere, a torso box between the shoulders and below the neck, and a sphere per hand. Capsule
    lengths and the torso box follow the skeleton exactly, so the drawn and colliding body is the
    one the metrics measure.
    """

    SEGMENT_PARTS = tuple(f"seg{i}" for i in range(len(SEGMENTS)))
    PARTS = (*SEGMENT_PARTS, "head", "torso", "left_hand", "right_hand")

    @staticmethod
    def add_to(spec: mujoco.MjSpec) -> None:
        """Add the body's mocap bodies and geoms to ``spec``'s world body."""
        capsule, sphere, box = (
            mujoco.mjtGeom.mjGEOM_CAPSULE,
            mujoco.mjtGeom.mjGEOM_SPHERE,
            mujoco.mjtGeom.mjGEOM_BOX,
        )
        shapes = [(capsule, [r, 0.1, 0.0]) for r in SEGMENT_RADII]
        shapes += [
            (sphere, [HEAD_RADIUS, 0.0, 0.0]),
            (box, [0.15, TORSO_HALF_DEPTH, 0.2]),
            (sphere, [HAND_RADIUS, 0.0, 0.0]),
            (sphere, [HAND_RADIUS, 0.0, 0.0]),
        ]
        for part, (kind, size) in zip(HumanBody.PARTS, shapes, strict=True):
            body = spec.worldbody.add_body(name=HUMAN_PREFIX + part, mocap=True, pos=[3.0, 0.0, 1.0])
            body.add_geom(
                name=HUMAN_PREFIX + part,
                type=kind,
                size=size,
                rgba=HUMAN_RGBA,
                contype=HUMAN_CONTYPE,
                conaffinity=HUMAN_CONAFFINITY,
                group=1,
            )

    def __init__(self, model: mujoco.MjModel) -> None:
        body_ids = [model.body(HUMAN_PREFIX + p).id for p in self.PARTS]
        self.geom_ids = np.array([model.geom(HUMAN_PREFIX + p).id for p in self.PARTS])
        self.mocap_ids = np.array([model.body_mocapid[b] for b in body_ids])
        n_seg = len(SEGMENTS)
        # MuJoCo numbers mocap bodies in the order they were added, so the parts are contiguous.
        first = int(self.mocap_ids[0])
        if not np.array_equal(self.mocap_ids, np.arange(first, first + len(self.PARTS))):
            raise RuntimeError("the human's mocap bodies must be contiguous; build them with add_to")
        self._seg = slice(first, first + n_seg)
        self._head, self._torso = (int(i) for i in self.mocap_ids[n_seg : n_seg + 2])  # then the hands
        g0 = int(self.geom_ids[0])
        if not np.array_equal(self.geom_ids, np.arange(g0, g0 + len(self.PARTS))):
            raise RuntimeError("the human's geoms must be contiguous; build them with add_to")
        self._seg_geoms = slice(g0, g0 + n_seg)
        self._torso_geom = g0 + n_seg + 1
        self._all = slice(first, first + len(self.PARTS))
        self._seg_radius = np.array(SEGMENT_RADII)
        # Linear maps from the 9 joints: part positions (segment midpoints, head, torso, hands)
        # and part axes (the 7 segments, then shoulder line and spine for the torso box).
        self._to_position = np.zeros((len(self.PARTS), 9))
        self._to_axis = np.zeros((n_seg + 2, 9))
        for i, (a, b) in enumerate(SEGMENTS):
            self._to_position[i, [a, b]] = 0.5
            self._to_axis[i, a], self._to_axis[i, b] = -1.0, 1.0
        for i, joint in enumerate((HEAD, TORSO, L_HAND, R_HAND)):
            self._to_position[n_seg + i, joint] = 1.0
        self._to_axis[n_seg, [L_SHOULDER, R_SHOULDER]] = (-1.0, 1.0)
        self._to_axis[n_seg + 1, [TORSO, NECK]] = (-1.0, 1.0)
        self._torso_mat = np.empty(9)
        self._kernel_maps = (
            np.array([a for a, _ in SEGMENTS]), np.array([b for _, b in SEGMENTS]),
            np.array([HEAD, TORSO, L_HAND, R_HAND]), np.array([L_SHOULDER, R_SHOULDER]), np.array([TORSO, NECK]),
            self._seg_radius,
        )
        # set_keyframes' second frame and its part states: the next call's first frame.
        self._last_b: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        # The compiled set_keyframes' arrays, written in place: the key frames' part states
        # (frame b's carried to the next call; its frame NaN before the first, which never
        # matches), the blend's start and difference.
        n_parts = len(self.PARTS)
        self._keys_b = (
            np.full((N_JOINTS, 3), np.nan), np.empty((n_parts, 3)), np.empty((n_seg + 1, 4)), np.empty((n_seg + 1, 3)),
        )
        self._keys_a = (np.empty((n_parts, 3)), np.empty((n_seg + 1, 4)), np.empty((n_seg + 1, 3)))
        self._pos_a, self._pos_d = np.zeros((n_parts, 3)), np.zeros((n_parts, 3))
        self._quat_a, self._quat_d = np.zeros((n_seg + 1, 4)), np.zeros((n_seg + 1, 4))
        model.geom_aabb[self._seg_geoms, 3:5] = self._seg_radius[:, None]

    def part_states(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact part poses and sizes for a skeleton ``(9, 3)`` (in one compiled call,
        :func:`kernels.part_states`; :meth:`part_states_reference` is the plain version).

        Returns:
            ``(11, 3)`` part positions, ``(8, 4)`` quaternions (7 segments then the torso box),
            ``(8, 3)`` geom sizes (7 capsules then the box).
        """
        if not native.available():  # the kernel calls MuJoCo's mju_mat2Quat from compiled code
            return self.part_states_reference(positions)
        n = len(SEGMENTS)
        pos, quat, size = np.empty((len(self.PARTS), 3)), np.empty((n + 1, 4)), np.empty((n + 1, 3))
        kernels.part_states(
            np.ascontiguousarray(positions, dtype=float), *self._kernel_maps, _MIN_HALF, TORSO_HALF_DEPTH,
            self._torso_mat, pos, quat, size,
        )
        return pos, quat, size

    def part_states_reference(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`part_states` in numpy."""
        pos = self._to_position @ positions
        axes = self._to_axis @ positions
        seg = axes[:-2]
        length = np.sqrt((seg * seg).sum(axis=1))
        quat = np.zeros((len(SEGMENTS) + 1, 4))
        # Quaternion taking +z onto the axis: (|s| + s_z, -s_y, s_x, 0), then normalised.
        quat[:-1, 0] = length + seg[:, 2]
        quat[:-1, 1] = -seg[:, 1]
        quat[:-1, 2] = seg[:, 0]
        norm = np.sqrt((quat[:-1] * quat[:-1]).sum(axis=1))
        flipped = norm < 1e-9  # a segment pointing straight down, or of zero length
        quat[:-1][flipped] = (0.0, 1.0, 0.0, 0.0)
        norm[flipped] = 1.0
        quat[:-1] /= norm[:, None]
        size = np.zeros((len(SEGMENTS) + 1, 3))
        size[:-1, 0] = self._seg_radius
        size[:-1, 1] = np.maximum(0.5 * length, _MIN_HALF)
        quat[-1], size[-1] = self._torso_frame(axes[-2:].tolist())
        return pos, quat, size

    def _torso_frame(self, axes: list[list[float]]) -> tuple[np.ndarray, tuple[float, float, float]]:
        (lx, ly, lz), (ux, uy, uz) = axes
        lx, ly, lz, yx, yy, yz, ux, uy, uz, width, height = kernels.torso_axes(lx, ly, lz, ux, uy, uz)
        self._torso_mat[:] = (lx, yx, ux, ly, yy, uy, lz, yz, uz)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self._torso_mat)
        # The torso point lies midway between shoulders and hips, so the box spans hips to neck.
        return quat, (max(0.5 * width, _MIN_HALF), TORSO_HALF_DEPTH, max(height, _MIN_HALF))

    def _set_sizes(self, model: mujoco.MjModel, size: np.ndarray) -> None:
        # MuJoCo culls contacts with the bounding sphere and box: keep them in step with the size.
        n = len(SEGMENTS)
        g, t = self._seg_geoms, self._torso_geom
        model.geom_size[g] = size[:n]
        model.geom_rbound[g] = size[:n, 1] + size[:n, 0]
        model.geom_aabb[g, 5] = size[:n, 1] + size[:n, 0]
        model.geom_size[t] = size[n]
        model.geom_rbound[t] = float(np.linalg.norm(size[n]))
        model.geom_aabb[t, 3:] = size[n]

    def update(self, model: mujoco.MjModel, data: mujoco.MjData, positions: np.ndarray) -> None:
        """Pose every part exactly from ``positions`` ``(9, 3)`` (world frame, metres)."""
        pos, quat, size = self.part_states(positions)
        data.mocap_pos[self._all] = pos
        data.mocap_quat[self._seg] = quat[:-1]
        data.mocap_quat[self._torso] = quat[-1]
        self._set_sizes(model, size)

    def set_keyframes(self, model: mujoco.MjModel, a: np.ndarray, b: np.ndarray) -> None:
        """Prepare :meth:`blend` between two stream frames ``a`` and ``b`` ``(9, 3)``.

        The parts are sized for the larger of the two frames, so between frames the drawn and
        colliding body never falls short of the skeleton. One compiled call
        (:func:`kernels.keyframes`; :meth:`set_keyframes_reference` is the plain version).
        """
        if not native.available():  # part_states calls MuJoCo from compiled code
            self.set_keyframes_reference(model, a, b)
            return
        kernels.keyframes(
            np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float), *self._keyframe_state(model)
        )
        # The blend starts at frame a's states (keyframes wrote them to _keys_a).
        self._pos_a, self._quat_a = self._keys_a[0], self._keys_a[1]

    def _keyframe_state(self, model: mujoco.MjModel) -> tuple[Any, ...]:
        """:func:`kernels.keyframes`' arguments after the two frames: frame b carried to the
        next call and its states, the part tables, the blend's arrays it writes and the geoms
        it sizes."""
        return (
            *self._keys_b, *self._kernel_maps, _MIN_HALF, TORSO_HALF_DEPTH, self._torso_mat, *self._keys_a,
            self._pos_d, self._quat_d, model.geom_size, model.geom_rbound, model.geom_aabb, self._seg_geoms.start,
            self._torso_geom,
        )

    def advance_arguments(self, model: mujoco.MjModel) -> tuple[Any, ...] | None:
        """What :func:`kernels.run_ticks` takes last to set key frames up itself
        (:func:`kernels.advance_keyframe`: :meth:`set_keyframes`' kernel on these), or None
        before :meth:`set_keyframes` set the blend's arrays to the ones it writes."""
        if self._pos_a is not self._keys_a[0] or self._quat_a is not self._keys_a[1]:
            return None
        return self._keyframe_state(model)

    def set_keyframes_reference(self, model: mujoco.MjModel, a: np.ndarray, b: np.ndarray) -> None:
        """:meth:`set_keyframes` in numpy (its state apart from the compiled version's)."""
        last = self._last_b
        if last is not None and np.array_equal(last[0], a):  # the usual step to the next frame
            pos_a, quat_a, size_a = last[1:]
        else:
            pos_a, quat_a, size_a = self.part_states(a)
        pos_b, quat_b, size_b = self.part_states(b)
        self._last_b = (b.copy(), pos_b, quat_b.copy(), size_b)
        flip = (quat_a * quat_b).sum(axis=1) < 0.0  # same hemisphere for the blend
        quat_b[flip] *= -1.0
        self._pos_a, self._pos_d = pos_a, pos_b - pos_a
        self._quat_a, self._quat_d = quat_a, quat_b - quat_a
        self._set_sizes(model, np.maximum(size_a, size_b))

    @property
    def first(self) -> int:
        """The first part's mocap index (the segments, head, torso and hands follow)."""
        return self._seg.start

    @property
    def torso(self) -> int:
        """The torso box's mocap index."""
        return self._torso

    @property
    def keyframe_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(pos_a, pos_d, quat_a, quat_d)`` of the current key frames (:func:`kernels.blend`)."""
        return self._pos_a, self._pos_d, self._quat_a, self._quat_d

    def blend(self, data: mujoco.MjData, w: float) -> None:
        """Pose the parts a fraction ``w`` in [0, 1] of the way between the key frames.

        Positions blend linearly (exactly as the skeleton's joints do); orientations by
        normalised linear blending, which MuJoCo normalises when it reads mocap quaternions.
        """
        kernels.blend(
            self._pos_a, self._pos_d, self._quat_a, self._quat_d, w, data.mocap_pos, data.mocap_quat,
            self._seg.start, self._torso,
        )

    def blend_reference(self, data: mujoco.MjData, w: float) -> None:
        """:meth:`blend` in numpy (the plain version the tests hold the kernel to)."""
        pos, quat = kernels.blend_reference(self._pos_a, self._pos_d, self._quat_a, self._quat_d, w)
        data.mocap_pos[self._all] = pos
        data.mocap_quat[self._seg] = quat[:-1]
        data.mocap_quat[self._torso] = quat[-1]


@dataclass(frozen=True)
class PickPlaceProps:
    """Where the pick-and-place props go (world frame, metres).

    Attributes:
        pick: ``(3,)`` centre of the cube at the pick point.
        place: ``(3,)`` centre of the cube at the place point.
        cube_half: half edge of the cube.
        cube_mass: kg.
    """

    pick: np.ndarray
    place: np.ndarray
    cube_half: float = 0.025
    cube_mass: float = 0.1

    def __post_init__(self) -> None:
        for name in ("pick", "place"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,) or not np.isfinite(value).all():
                raise ValueError(f"{name} must be a finite (x, y, z) point in metres; got {value!r}")
            if value[2] - self.cube_half <= 0.0:
                raise ValueError(
                    f"{name} {value.tolist()} must be more than the cube's half size "
                    f"({self.cube_half} m) above z = 0, the top of the table the robot stands on"
                )
            object.__setattr__(self, name, value)


def _add_pedestal(spec: mujoco.MjSpec, name: str, centre: np.ndarray, cube_half: float) -> None:
    # A post narrower than the cube, so the gripper's palm clears it in a side grasp.
    top = float(centre[2]) - cube_half
    half = 0.8 * cube_half
    spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half, half, 0.5 * top],
        pos=[float(centre[0]), float(centre[1]), 0.5 * top],
        rgba=[0.55, 0.55, 0.6, 1.0],
    )


def _look_at(pos: Sequence[float], target: Sequence[float]) -> list[float]:
    """MuJoCo camera ``xyaxes`` for a camera at ``pos`` looking at ``target`` with z up."""
    forward = np.subtract(target, pos, dtype=float)
    forward /= np.linalg.norm(forward)
    x = np.cross(forward, (0.0, 0.0, 1.0))
    x /= np.linalg.norm(x)
    y = np.cross(x, forward)
    return [*x.tolist(), *y.tolist()]


#: Top of the robot's table (x range, y range), world frame: it carries the pick and place posts.
TABLE_XY = ((-0.35, 0.75), (-0.75, 0.75))


def build_scene(
    target: npt.ArrayLike | None = None,
    props: PickPlaceProps | None = None,
    timestep: float = 0.001,
    table_height: float = 0.8,
) -> mujoco.MjSpec:
    """The scene as an editable spec: the Panda from :data:`PANDA_XML` with its base at the
    world origin on a table ``table_height`` m high (0: on the floor), the floor at
    ``z = -table_height``, lights, cameras, the human body, a target marker, and (when
    ``props`` is given) the cube and two posts."""
    if not (np.isfinite(table_height) and table_height >= 0):
        raise ValueError(f"table_height must be finite and >= 0 metres; got {table_height!r}")
    spec = mujoco.MjSpec.from_file(str(PANDA_XML))
    spec.option.timestep = timestep
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    world = spec.worldbody
    floor_z = -float(table_height)
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[4.0, 4.0, 0.05],
        pos=[0.0, 0.0, floor_z], rgba=[0.55, 0.58, 0.62, 1],
    )
    if table_height > 0:
        (x0, x1), (y0, y1) = TABLE_XY
        world.add_geom(
            name="table", type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5 * table_height],
            pos=[0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * floor_z], rgba=[0.45, 0.36, 0.28, 1],
        )
    spec.add_texture(
        name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.75, 0.82, 0.9], rgb2=[0.35, 0.4, 0.5], width=64, height=64,
    )
    # Shadows and reflections off: software rendering is several times faster without them.
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    world.add_light(pos=[0.8, -1.5, 3.0], dir=[0.0, 0.4, -1.0], castshadow=False, type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    for name, pos, look_at in (
        ("overview", (2.3, -2.3, 1.3), (0.75, 0.0, 0.25)),
        ("side", (0.9, -3.4, 0.6), (0.9, 0.0, 0.2)),
        ("top", (0.9, -0.01, 3.6), (0.9, 0.0, 0.0)),
    ):
        world.add_camera(name=name, pos=list(pos), xyaxes=_look_at(pos, look_at))
    marker = world.add_body(
        name="target", mocap=True, pos=[0.5, 0.0, 0.5] if target is None else np.asarray(target, dtype=float).tolist()
    )
    marker.add_geom(
        name="target", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.02, 0, 0], rgba=TARGET_RGBA,
        contype=0, conaffinity=0, group=2,
    )
    HumanBody.add_to(spec)
    if props is not None:
        _add_pedestal(spec, "pick_pedestal", props.pick, props.cube_half)
        _add_pedestal(spec, "place_pedestal", props.place, props.cube_half)
        cube = world.add_body(name="cube", pos=props.pick.tolist())
        cube.add_freejoint(name="cube_free")
        cube.add_geom(
            name="cube", type=mujoco.mjtGeom.mjGEOM_BOX, size=[props.cube_half] * 3,
            mass=props.cube_mass, rgba=[0.9, 0.2, 0.2, 1], friction=[1.5, 0.01, 0.001],
        )
    return spec


def robot_geom_mask(model: mujoco.MjModel, prefix: str = "panda_") -> np.ndarray:
    """Boolean ``(ngeom,)`` mask of the robot's geoms."""
    return np.array([(model.geom(i).name or "").startswith(prefix) for i in range(model.ngeom)])


def human_geom_mask(model: mujoco.MjModel) -> np.ndarray:
    """Boolean ``(ngeom,)`` mask of the person's geoms."""
    return np.array([(model.geom(i).name or "").startswith(HUMAN_PREFIX) for i in range(model.ngeom)])
