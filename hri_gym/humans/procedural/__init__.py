"""Procedural upper-body motion: body shapes, an analytic arm IK and motion primitives.

Everything here is the project's own and needs no data files. A body is a rigid chain on the
9-point skeleton (order in :mod:`hri_gym.humans.skeleton`) with constant bone lengths:

* a hip pivot (not a skeleton point) carries the spine; leaning forward rotates the spine about it
  and crouching lowers it (knee bend, the legs are implicit);
* the torso point lies ``hip_drop`` up the spine, the neck ``torso_neck`` above the torso, the
  shoulders ``shoulder_width / 2`` to either side of the neck (the neck is their mean), and the
  head ``neck_head`` above the neck, pitched forward by the head pitch on top of the lean;
* each arm is a 2-link chain shoulder -> elbow -> hand, placed either by joint angles
  (:func:`arm_fk`) or by a hand target (:func:`arm_ik`, elbow down/out, reach clamped).

Heading is the yaw of the facing direction ``f = (cos h, sin h, 0)``; the person's left is
``z x f = (-sin h, cos h, 0)``: a person facing the robot from the +x side (``h = pi``) has the
left shoulder on the -y side.

:class:`MotionPlan` strings primitives (wait, walk, turn, posture changes, reaches) into a
timeline and renders it at the stream rate, with idle sway and a walking gait on top.

Modules: :mod:`.body` (shapes, arm IK/FK, skeleton composition, postures), :mod:`.profiles`
(time profiles, idle sway), :mod:`.plan` (the timeline).
"""

from __future__ import annotations

from hri_gym.humans.procedural.body import GAIT_SPEED as GAIT_SPEED
from hri_gym.humans.procedural.body import LEFT as LEFT
from hri_gym.humans.procedural.body import REST_ANGLES as REST_ANGLES
from hri_gym.humans.procedural.body import RIGHT as RIGHT
from hri_gym.humans.procedural.body import BodyShape as BodyShape
from hri_gym.humans.procedural.body import Posture as Posture
from hri_gym.humans.procedural.body import arm_fk as arm_fk
from hri_gym.humans.procedural.body import arm_ik as arm_ik
from hri_gym.humans.procedural.body import compose_skeleton as compose_skeleton
from hri_gym.humans.procedural.body import default_pole as default_pole
from hri_gym.humans.procedural.body import head_offset as head_offset
from hri_gym.humans.procedural.body import heading_frame as heading_frame
from hri_gym.humans.procedural.body import hip_to_torso as hip_to_torso
from hri_gym.humans.procedural.body import lowered_head_posture as lowered_head_posture
from hri_gym.humans.procedural.plan import Motion as Motion
from hri_gym.humans.procedural.plan import MotionPlan as MotionPlan
from hri_gym.humans.procedural.plan import wrap_angle as wrap_angle
from hri_gym.humans.procedural.profiles import IdleSway as IdleSway
from hri_gym.humans.procedural.profiles import Profile as Profile
from hri_gym.humans.procedural.profiles import min_jerk as min_jerk
from hri_gym.humans.procedural.profiles import reach_weight as reach_weight
from hri_gym.humans.procedural.profiles import walk_profile as walk_profile
