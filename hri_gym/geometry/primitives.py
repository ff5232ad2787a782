"""The skeleton's primitives as tables: case codes, the 17 primitives and their regions, and
every region as bounded segments (the obstacle's slots)."""

from __future__ import annotations

import numpy as np

from hri_gym.humans.skeleton import (
    JOINT_NAMES,
    N_JOINTS,
    REGION_HAS_TRIANGLE,
    REGION_POINTS,
    REGION_SEGMENTS,
    REGIONS,
    SEGMENT_NAMES,
    SEGMENTS,
    TORSO_TRIANGLE,
)

# Case codes (thesis 5.2.3): where the closest point of a primitive to a robot point lies, and so
# which VFI row it gives.
#: Case 3: a joint, a triangle vertex or a segment endpoint -> squared point-point distance row
#: (thesis eq. 5.22/5.23).
POINT = 0
#: Case 2: inside a segment or a triangle edge -> squared point-line distance row (eq. 5.24/5.27).
SEGMENT = 1
#: Case 1: inside the torso triangle -> signed point-plane distance row (eq. 5.28/5.30).
PLANE = 2
#: No valid primitive (a joint it needs was lost).
MISSING = -1


# A triangle is degenerate (numerically a segment or a point) when
# |(b - a) x (c - a)| <= _TRI_TOL * (|b - a|^2 + |c - a|^2) (twice its area against its size); it
# then has no plane and its distance comes from its edges.
_TRI_TOL = 1e-9

# ---------------------------------------------------------------------------------------------
# The 17 skeleton primitives: 9 points, 7 segments, 1 torso triangle, in this order.
# ---------------------------------------------------------------------------------------------
#: Edges of the torso triangle ``(a, b, c) = TORSO_TRIANGLE``: a->b, b->c, c->a.
TRIANGLE_EDGES: tuple[tuple[int, int], ...] = (
    (TORSO_TRIANGLE[0], TORSO_TRIANGLE[1]),
    (TORSO_TRIANGLE[1], TORSO_TRIANGLE[2]),
    (TORSO_TRIANGLE[2], TORSO_TRIANGLE[0]),
)
#: Every bounded edge a SEGMENT case can lie on: the 7 ``SEGMENTS`` (indices 0-6), then the 3
#: ``TRIANGLE_EDGES`` (7-9). The ``edge`` fields index this table.
EDGES: tuple[tuple[int, int], ...] = (*SEGMENTS, *TRIANGLE_EDGES)

N_PRIMITIVES = N_JOINTS + len(SEGMENTS) + 1
#: Index of the torso triangle among the primitives (the last one).
TRIANGLE_INDEX = N_PRIMITIVES - 1
#: Primitive names: the joints, the segments, ``"torso_triangle"``.
PRIMITIVE_NAMES: tuple[str, ...] = (*JOINT_NAMES, *SEGMENT_NAMES, "torso_triangle")
#: ``(17,)`` kind of each primitive: POINT (a joint), SEGMENT (a bounded segment), PLANE (the
#: bounded triangle).
PRIMITIVE_KIND: np.ndarray = np.array(
    [POINT] * N_JOINTS + [SEGMENT] * len(SEGMENTS) + [PLANE], dtype=np.int64
)
#: ``(17, 3)`` skeleton joints of each primitive, padded with -1 (points use column 0, segments
#: columns 0-1, the triangle all three). The ``weights`` fields refer to these columns.
PRIMITIVE_JOINTS: np.ndarray = np.array(
    [[j, -1, -1] for j in range(N_JOINTS)]
    + [[a, b, -1] for a, b in SEGMENTS]
    + [list(TORSO_TRIANGLE)],
    dtype=np.int64,
)


def _region_tables() -> tuple[np.ndarray, np.ndarray]:
    mask = np.zeros((len(REGIONS), N_PRIMITIVES), dtype=bool)
    for r, name in enumerate(REGIONS):
        mask[r, list(REGION_POINTS[name])] = True
        mask[r, [N_JOINTS + s for s in REGION_SEGMENTS[name]]] = True
        mask[r, TRIANGLE_INDEX] = REGION_HAS_TRIANGLE[name]
    if not (mask.sum(axis=0) == 1).all():  # pragma: no cover - guards the skeleton tables
        raise RuntimeError("every primitive must belong to exactly one region")
    return mask, mask.argmax(axis=0)


#: ``(3, 17)`` boolean: the primitives of each region (rows in ``skeleton.REGIONS`` order).
#: ``PRIMITIVE_REGION``: ``(17,)`` the region index of each primitive.
REGION_MASK, PRIMITIVE_REGION = _region_tables()
for _table in (REGION_MASK, PRIMITIVE_REGION, PRIMITIVE_JOINTS, PRIMITIVE_KIND):
    _table.setflags(write=False)


# ---------------------------------------------------------------------------------------------
# The obstacle's slots (hri_gym.geometry.obstacle): every region as bounded segments.
# ---------------------------------------------------------------------------------------------


def _obstacle_slots() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    # Every region as bounded segments: its skeleton segments, the torso triangle's edges, and
    # its points as zero-length segments (they still count when a segment through them is lost).
    # Regions are padded to the same number of slots so one argmin serves all three. A slot
    # needs joints a, b and c valid: c is a triangle edge's third vertex (an edge belongs to the
    # triangle, which is lost with any of its vertices), else a again.
    per_region = []
    for name in REGIONS:
        triples = [(*SEGMENTS[s], SEGMENTS[s][0]) for s in REGION_SEGMENTS[name]]
        if REGION_HAS_TRIANGLE[name]:
            triples += [(ja, jb, TORSO_TRIANGLE[(k + 2) % 3]) for k, (ja, jb) in enumerate(TRIANGLE_EDGES)]
        triples += [(j, j, j) for j in REGION_POINTS[name]]
        per_region.append(triples)
    width = max(len(p) for p in per_region)
    slot_a = np.zeros((len(REGIONS), width), dtype=np.int64)
    slot_b = np.zeros((len(REGIONS), width), dtype=np.int64)
    slot_c = np.zeros((len(REGIONS), width), dtype=np.int64)
    used = np.zeros((len(REGIONS), width), dtype=bool)
    for r, triples in enumerate(per_region):
        for k, (ja, jb, jc) in enumerate(triples):
            slot_a[r, k], slot_b[r, k], slot_c[r, k], used[r, k] = ja, jb, jc, True
    return slot_a, slot_b, slot_c, used


_SLOT_A, _SLOT_B, _SLOT_C, _SLOT_USED = _obstacle_slots()
_TORSO_REGION = REGIONS.index("torso")
_TRI_A, _TRI_B, _TRI_C = TORSO_TRIANGLE
