"""The VAE predictor's pose representation and its data windows (numpy only, no torch)."""

from __future__ import annotations

import numpy as np
import pytest
from people import STANDING

from hri_gym.humans.datasets import Recording
from hri_gym.humans.prediction import prepare_history
from hri_gym.humans.prediction import representation as rep
from hri_gym.humans.prediction.motion_data import (
    DEFAULT_TEST,
    DEFAULT_VAL,
    assign_split,
    chain_mask,
    encode_windows,
    make_windows,
    static_windows,
)
from hri_gym.humans.skeleton import (
    L_ELBOW,
    L_HAND,
    L_SHOULDER,
    N_JOINTS,
    R_SHOULDER,
    TORSO,
    limb_lengths,
)


def _moving(n: int = 50, seed: int = 0) -> np.ndarray:
    """A standing person whose arms swing and who drifts a little, ``(n, 9, 3)``."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    pos = np.repeat(STANDING[None], n, axis=0).copy()
    pos[:, L_HAND, 0] += 0.2 * np.sin(2 * t)
    pos[:, L_ELBOW, 0] += 0.1 * np.sin(2 * t)
    pos += np.array([0.3, -0.2, 0.0]) * t[:, None, None]
    return pos + 0.002 * rng.standard_normal(pos.shape)


def _rotated(pos: np.ndarray, yaw: float, shift: np.ndarray) -> np.ndarray:
    return rep.rotate_z(pos, np.float64(yaw)) + shift


def test_normalisation_round_trip_and_unit_limbs() -> None:
    rng = np.random.default_rng(1)
    rel = rng.normal(size=(4, 7, N_JOINTS, 3))
    rel[..., TORSO, :] = 0.0
    lengths = rng.uniform(0.1, 0.5, size=(4, 8))
    norm = rep.normalise_limbs(rel, lengths)
    assert norm.shape == (4, 7, 8, 3)
    np.testing.assert_allclose(rep.denormalise_limbs(norm, lengths), rel, atol=1e-12)
    # A skeleton normalised by its own limb lengths has limbs of length 1.
    rel1 = STANDING - STANDING[TORSO]
    lengths1 = np.linalg.norm(rel1[1:] - rel1[list(rep.PARENT[1:])], axis=-1)
    own = limb_lengths(STANDING)  # the skeleton module's 8 lengths are the same set
    np.testing.assert_allclose(np.sort(lengths1), np.sort(own))
    n1 = rep.normalise_limbs(rel1[None], lengths1)[0]
    full = np.concatenate([np.zeros((1, 3)), n1])
    limbs = np.linalg.norm(full[1:] - full[list(rep.PARENT[1:])], axis=-1)
    np.testing.assert_allclose(limbs, 1.0, atol=1e-12)


def test_encode_decode_round_trip_any_heading() -> None:
    base = _moving(60)
    for yaw in (0.0, 0.7, -2.5, np.pi):
        pos = _rotated(base, yaw, np.array([1.0, -2.0, 0.3]))
        valid = np.ones(pos.shape[:2], bool)
        frame, ok, reason = rep.body_frame(pos, valid)
        assert ok and reason == ""
        limbs, torso = rep.encode(pos, frame)
        assert limbs.shape == (60, 8, 3) and torso.shape == (60, 3)
        np.testing.assert_allclose(torso[-1], 0.0, atol=1e-12)
        np.testing.assert_allclose(rep.decode(limbs, torso, frame), pos, atol=1e-12)
        # The body frame removes the heading: the same motion encodes the same way.
        if yaw == 0.0:
            ref = limbs
        else:
            np.testing.assert_allclose(limbs, ref, atol=1e-3)


def test_batched_encode_matches_single() -> None:
    wins = np.stack([_rotated(_moving(50, s), 0.5 * s, np.array([s, 0.0, 0.0])) for s in range(3)])
    valid = np.ones(wins.shape[:3], bool)
    frame, ok, _ = rep.body_frame(wins, valid)
    assert ok.all()
    limbs, torso = rep.encode(wins, frame)
    for i in range(3):
        f1, _, _ = rep.body_frame(wins[i], valid[i])
        l1, t1 = rep.encode(wins[i], f1)
        np.testing.assert_allclose(limbs[i], l1, atol=1e-12)
        np.testing.assert_allclose(torso[i], t1, atol=1e-12)


def test_heading_of_the_standing_person() -> None:
    # STANDING faces -x (its left is -y).
    yaw, ok = rep.estimate_heading(STANDING[None], np.ones((1, N_JOINTS), bool))
    assert ok
    assert abs(abs(float(yaw)) - np.pi) < 1e-9
    squeezed = STANDING.copy()
    squeezed[R_SHOULDER, :2] = squeezed[L_SHOULDER, :2]
    _, ok = rep.estimate_heading(squeezed[None], np.ones((1, N_JOINTS), bool))
    assert not ok


def test_limb_lengths_from_the_stream_and_when_they_cannot_be_estimated() -> None:
    pos = _moving(50)
    valid = np.ones((50, N_JOINTS), bool)
    lengths, ok = rep.estimate_limb_lengths(pos, valid)
    assert ok and lengths.shape == (8,)
    true = np.linalg.norm(STANDING[1:] - STANDING[list(rep.PARENT[1:])], axis=-1)
    np.testing.assert_allclose(lengths, true, atol=0.02)
    # The left elbow is only seen when the left hand isn't: the forearm can't be measured.
    valid[:, L_ELBOW] = np.arange(50) % 2 == 0
    valid[:, L_HAND] = ~valid[:, L_ELBOW]
    lengths, ok = rep.estimate_limb_lengths(pos, valid)
    assert not ok and np.isnan(lengths[rep.LIMBS.index((L_ELBOW, L_HAND))])
    _, ok, reason = rep.body_frame(rep.fill_gaps(pos, valid), valid)
    assert not ok and "limb lengths" in reason


def test_fill_gaps_matches_prepare_history() -> None:
    pos = _moving(50)
    valid = np.ones((50, N_JOINTS), bool)
    valid[:5, L_HAND] = False
    valid[20:30, L_ELBOW] = False
    valid[45:, TORSO] = False
    holes = pos.copy()
    holes[~valid] = np.nan
    ref = prepare_history(holes, valid, 50).positions
    np.testing.assert_array_equal(rep.fill_gaps(holes, valid), ref)
    batched = rep.fill_gaps(np.stack([holes, holes]), np.stack([valid, valid]))
    np.testing.assert_array_equal(batched[1], ref)


def test_mirror_is_an_involution_and_swaps_sides() -> None:
    pos = _moving(50)
    frame, _, _ = rep.body_frame(pos, np.ones((50, N_JOINTS), bool))
    limbs, torso = rep.encode(pos, frame)
    ml, mt = rep.mirror_body(limbs, torso)
    back_l, back_t = rep.mirror_body(ml, mt)
    np.testing.assert_array_equal(back_l, limbs)
    np.testing.assert_array_equal(back_t, torso)
    # The left hand's mirror image is the right hand's place, y negated.
    np.testing.assert_allclose(ml[:, L_HAND - 1 + 1, 1], -limbs[:, L_HAND - 1, 1])


def test_split_is_by_recording() -> None:
    names = [
        "buetepage/waving/pair_1_rec_0_user_1",
        "buetepage/waving/pair_1_rec_0_user_2",
        "buetepage/waving/pair_4_rec_1_user_1",
        "buetepage/rocket/pair_2_rec_0_user_1",
        "buetepage/rocket/pair_10_rec_0_user_1",
        "thumm/CollaborativeHammering/8",
        "thumm/CollaborativeHammering/7",
        "thumm/CollaborativeHammering/1",
    ]
    split = assign_split(names, DEFAULT_TEST, DEFAULT_VAL)
    assert split["test"] == [names[0], names[1], names[5]]
    assert split["val"] == [names[2], names[6]]
    assert split["train"] == [names[3], names[4], names[7]]


def _recording(pos: np.ndarray, valid: np.ndarray | None = None, name: str = "buetepage/a/pair_0_rec_0_user_1") -> Recording:
    return Recording(name, pos, np.ones(pos.shape[:2], bool) if valid is None else valid, dataset="buetepage")


def test_windows_static_windows_and_encoding() -> None:
    pos = _moving(130)
    valid = np.ones((130, N_JOINTS), bool)
    valid[100:104, L_HAND] = False  # in a future part: masked targets
    rec = _recording(pos, valid)
    short = _recording(_moving(60), name="buetepage/a/pair_0_rec_1_user_1")
    w = make_windows([rec, short], 50, 50, stride=5)
    assert len(w) == 7 and w.positions.shape == (7, 100, 9, 3)
    assert (w.clip == 0).all()
    enc = encode_windows(w)
    assert len(enc) == 7
    assert enc.limbs_in.shape == (7, 50, 8, 3) and enc.limbs_target.shape == (7, 50, 8, 3)
    assert enc.torso_in.shape == (7, 50, 3) and enc.torso_target.shape == (7, 50, 3)
    assert not enc.limbs_mask.all() and np.isfinite(enc.limbs_target).all()
    np.testing.assert_array_equal(enc.limbs_mask, chain_mask(w.valid[enc.keep, 50:]))
    st = static_windows(w, 4, np.random.default_rng(0), noise=(0.0, 0.0))
    assert len(st) == 4
    np.testing.assert_allclose(np.ptp(st.positions, axis=1), 0.0, atol=1e-6)
    enc_st = encode_windows(st)
    np.testing.assert_allclose(enc_st.limbs_target, 0.0, atol=1e-5)
    np.testing.assert_allclose(enc_st.torso_target, 0.0, atol=1e-5)


def test_encode_windows_with_nothing_usable_says_so() -> None:
    pos = np.repeat(STANDING[None], 100, axis=0).copy()
    pos[:, R_SHOULDER] = pos[:, L_SHOULDER]  # no shoulder line: no heading, no limb lengths
    w = make_windows([_recording(pos)], 50, 50)
    with pytest.raises(ValueError, match="no usable window"):
        encode_windows(w)


def test_the_package_works_without_torch() -> None:
    """``import hri_gym`` and the baselines need no torch; the VAE says which extra it needs."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import hri_gym, hri_gym.humans.prediction as p\n"
        "from hri_gym.humans.prediction import representation, motion_data\n"
        "from hri_gym.humans.prediction import *\n"
        "p.ZeroVelocityPredictor()\n"
        "try:\n"
        "    p.VAEPredictor\n"
        "except ImportError as e:\n"
        "    print('ImportError:', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "ImportError:" in out.stdout and "predict" in out.stdout, out.stdout + out.stderr
