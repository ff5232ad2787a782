"""From a colour + depth frame to a checked 9-point skeleton in the world frame (thesis ch. 3).

The stages, each a function or class of its own so it can be tested on synthetic input:

1. **Detection** (:class:`MediaPipePose`, :class:`MediaPipeTasksPose`): MediaPipe's 33 pose
   landmarks in its tracking (video) mode, as :class:`Landmarks` (pixels, visibility, and
   MediaPipe's metric 3D "world" landmarks relative to the hip centre).
2. **Mapping** (:func:`map_landmarks`, thesis Table 3.1): 33 points -> the 9 of
   :data:`~hri_gym.humans.skeleton.JOINT_NAMES`; a joint is observed when every landmark it is
   made of is visible (``min_visibility``) and inside the image.
3. **Anchoring** (thesis 3.4): the 3D position of the left shoulder in the camera frame from the
   depth image (median of the valid depth around its pixel, deprojected through the
   intrinsics), falling back to the right shoulder, then the nose.
4. **Scale** (thesis eq. 3.1): ``s_f = |x_p1(camera) - x_p2(camera)| / |x_p1(MediaPipe) -
   x_p2(MediaPipe)|`` for the shoulders, falling back to a shoulder and its elbow, then an elbow
   and its hand; the skeleton is MediaPipe's shape scaled by ``s_f`` about the anchor (about
   the torso with ``scale_about="torso"``, as the thesis words it).
5. **Per-joint depth** (``depth_mode="per_joint"``, the default; beyond the thesis): every
   observed joint placed by its own depth sample, moved from the skin to the joint's centre,
   checked against the bones, falling back to the estimate of 4 where the depth is missing or
   inconsistent (:mod:`~hri_gym.humans.live.depth`). ``depth_mode="anchor"`` is the thesis's
   method: the estimate of 4 for every joint.
6. **Checks** (thesis 3.5): camera covered (nobody detected and the depth image mostly too
   close), scale factor outside ``scale_range`` or measured limb shorter than
   ``min_limb_length`` for every pair that could give the scale (a foreshortened pair, as the
   shoulders of a person seen from the side, hands over to the next), jump from the previous
   pose (mean square joint displacement above ``max_jump_mse``). A rejected frame has no valid
   joint; its reason is counted.
7. **World frame**: through the :class:`~hri_gym.humans.live.camera.CameraPose`.

:class:`SkeletonBuilder` does 2-7 with numpy only; :class:`LivePipeline` joins a frame source, a
detector and a builder.

Modules: :mod:`.landmarks` (stage 2's mapping and the reasons), :mod:`.builder` (stages 2-7),
:mod:`.detectors` (stage 1), :mod:`.pipeline`.
"""

from __future__ import annotations

from hri_gym.humans.live.pose.builder import PoseConfig as PoseConfig
from hri_gym.humans.live.pose.builder import SkeletonBuilder as SkeletonBuilder
from hri_gym.humans.live.pose.builder import SkeletonFrame as SkeletonFrame
from hri_gym.humans.live.pose.detectors import MediaPipePose as MediaPipePose
from hri_gym.humans.live.pose.detectors import MediaPipeTasksPose as MediaPipeTasksPose
from hri_gym.humans.live.pose.detectors import PoseDetector as PoseDetector
from hri_gym.humans.live.pose.detectors import make_detector as make_detector
from hri_gym.humans.live.pose.landmarks import ANCHORS as ANCHORS
from hri_gym.humans.live.pose.landmarks import CONSENSUS_TOLERANCE as CONSENSUS_TOLERANCE
from hri_gym.humans.live.pose.landmarks import COVERED as COVERED
from hri_gym.humans.live.pose.landmarks import DEPTH_MODES as DEPTH_MODES
from hri_gym.humans.live.pose.landmarks import JUMP as JUMP
from hri_gym.humans.live.pose.landmarks import LANDMARK_NAMES as LANDMARK_NAMES
from hri_gym.humans.live.pose.landmarks import MAPPING as MAPPING
from hri_gym.humans.live.pose.landmarks import N_LANDMARKS as N_LANDMARKS
from hri_gym.humans.live.pose.landmarks import NO_ANCHOR_DEPTH as NO_ANCHOR_DEPTH
from hri_gym.humans.live.pose.landmarks import NO_PERSON as NO_PERSON
from hri_gym.humans.live.pose.landmarks import NO_SCALE as NO_SCALE
from hri_gym.humans.live.pose.landmarks import OK as OK
from hri_gym.humans.live.pose.landmarks import REASONS as REASONS
from hri_gym.humans.live.pose.landmarks import SCALE_OUT_OF_RANGE as SCALE_OUT_OF_RANGE
from hri_gym.humans.live.pose.landmarks import SCALE_PAIRS as SCALE_PAIRS
from hri_gym.humans.live.pose.landmarks import SHORT_LIMB as SHORT_LIMB
from hri_gym.humans.live.pose.landmarks import Landmarks as Landmarks
from hri_gym.humans.live.pose.landmarks import map_landmarks as map_landmarks
from hri_gym.humans.live.pose.pipeline import LivePipeline as LivePipeline
from hri_gym.humans.live.pose.pipeline import StageTimes as StageTimes

__all__ = [
    "ANCHORS",
    "DEPTH_MODES",
    "LANDMARK_NAMES",
    "MAPPING",
    "REASONS",
    "SCALE_PAIRS",
    "Landmarks",
    "LivePipeline",
    "MediaPipePose",
    "MediaPipeTasksPose",
    "PoseConfig",
    "PoseDetector",
    "SkeletonBuilder",
    "SkeletonFrame",
    "make_detector",
    "map_landmarks",
]

