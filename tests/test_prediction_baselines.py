"""The predictor interface (`Prediction`, `Predictor`, `PoseHistory`) and the two baselines."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
from people import STANDING

from hri_gym.humans.perception import PerceivedHuman
from hri_gym.humans.prediction import (
    ConstantVelocityPredictor,
    PoseHistory,
    Prediction,
    Predictor,
    ZeroVelocityPredictor,
    prepare_history,
)
from hri_gym.humans.skeleton import HEAD, L_HAND, N_JOINTS, R_HAND, HumanPose
from hri_gym.humans.source import ArrayHuman

RATE = 30.0
L = 50
H = 50


def _static(n: int = L) -> np.ndarray:
    return np.repeat(STANDING[None], n, axis=0)


def _linear(velocity: np.ndarray, n: int = L, start: np.ndarray = STANDING) -> np.ndarray:
    """``(n, 9, 3)``: ``start`` moving at ``velocity`` ((3,) or (9, 3), m/s), last frame at t = 0."""
    t = (np.arange(n) - (n - 1)) / RATE
    return start[None] + t[:, None, None] * np.broadcast_to(velocity, (N_JOINTS, 3))[None]


def _future(velocity: np.ndarray, h: int = H, start: np.ndarray = STANDING) -> np.ndarray:
    t = np.arange(1, h + 1) / RATE
    return start[None] + t[:, None, None] * np.broadcast_to(velocity, (N_JOINTS, 3))[None]


# ---------------------------------------------------------------------------------------------
# Prediction
# ---------------------------------------------------------------------------------------------


def test_prediction_value() -> None:
    mean = np.repeat(STANDING[None], 4, axis=0)
    sigma = np.zeros((4, 9, 3))
    sigma[:, :, 0] = 0.03
    sigma[:, :, 1] = 0.04
    p = Prediction(mean, sigma, rate_hz=30.0, made_at=2.0)
    mean[0, 0, 0] = 99.0  # stored as a copy
    assert p.mean[0, 0, 0] == 0.0
    assert not p.mean.flags.writeable and not p.sigma.flags.writeable
    with pytest.raises(ValueError):
        p.mean[0, 0, 0] = 1.0
    assert p.horizon == 4
    assert p.horizon_s == pytest.approx(4 / 30)
    np.testing.assert_allclose(p.times, 2.0 + np.array([1, 2, 3, 4]) / 30.0)
    assert p.point_sigma.shape == (4, 9)
    np.testing.assert_allclose(p.point_sigma, 0.05)
    assert not p.point_sigma.flags.writeable and not p.times.flags.writeable
    with pytest.raises(AttributeError):
        p.made_at = 3.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("mean", "sigma", "kwargs", "match"),
    [
        (np.zeros((4, 8, 3)), np.zeros((4, 8, 3)), {}, r"mean must have shape \(H, 9, 3\)"),
        (np.zeros((0, 9, 3)), np.zeros((0, 9, 3)), {}, r"H >= 1"),
        (np.zeros((9, 3)), np.zeros((9, 3)), {}, r"mean must have shape"),
        (np.zeros((4, 9, 3)), np.zeros((3, 9, 3)), {}, r"sigma must have the shape of mean"),
        (
            np.full((4, 9, 3), np.nan),
            np.zeros((4, 9, 3)),
            {},
            r"mean must be finite.*frame 0, joint 'torso'",
        ),
        (np.zeros((4, 9, 3)), np.full((4, 9, 3), -0.1), {}, r"sigma must be finite and >= 0"),
        (np.zeros((4, 9, 3)), np.full((4, 9, 3), np.inf), {}, r"sigma must be finite and >= 0"),
        (np.zeros((4, 9, 3)), np.zeros((4, 9, 3)), {"rate_hz": 0.0}, r"rate_hz must be positive and finite \(Hz\)"),
        (
            np.zeros((4, 9, 3)),
            np.zeros((4, 9, 3)),
            {"made_at": math.nan},
            r"made_at must be a finite",
        ),
    ],
)
def test_prediction_validation(
    mean: np.ndarray, sigma: np.ndarray, kwargs: dict, match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        Prediction(mean, sigma, **kwargs)


# ---------------------------------------------------------------------------------------------
# The protocol and the shared input checks
# ---------------------------------------------------------------------------------------------


class _Duck:
    history_length = 50
    horizon = 50
    rate_hz = 30.0

    def predict(self, history, mask=None, *, made_at=0.0):
        raise NotImplementedError


def test_protocol_isinstance() -> None:
    assert isinstance(ZeroVelocityPredictor(), Predictor)
    assert isinstance(ConstantVelocityPredictor(), Predictor)
    assert isinstance(_Duck(), Predictor)
    assert not isinstance(object(), Predictor)
    for p in (ZeroVelocityPredictor(), ConstantVelocityPredictor()):
        assert (p.history_length, p.horizon, p.rate_hz) == (50, 50, 30.0)


@pytest.mark.parametrize("cls", [ZeroVelocityPredictor, ConstantVelocityPredictor])
def test_bad_input(cls: type) -> None:
    pred = cls()
    with pytest.raises(ValueError, match=r"history must have shape \(50, 9, 3\).*got \(49, 9, 3\)"):
        pred.predict(_static(49))
    with pytest.raises(ValueError, match=r"history must have shape"):
        pred.predict(np.zeros((50, 8, 3)))
    h = _static()
    h[10, HEAD] = np.nan
    with pytest.raises(
        ValueError, match=r"NaN or infinite position marked valid.*frame 10, joint 'head'"
    ):
        pred.predict(h)
    mask = np.ones((L, N_JOINTS), dtype=bool)
    mask[10, HEAD] = False
    assert np.isfinite(pred.predict(h, mask).mean).all()  # NaN where the mask says missing is fine
    mask[:, L_HAND] = False
    with pytest.raises(ValueError, match=r"joint\(s\) 'left_hand' never valid"):
        pred.predict(h, mask)
    with pytest.raises(ValueError, match=r"history mask must have shape \(50, 9\)"):
        pred.predict(_static(), np.ones((50, 8), dtype=bool))
    with pytest.raises(ValueError, match=r"must be boolean"):
        pred.predict(_static(), np.ones((50, 9)))
    with pytest.raises(ValueError, match=r"made_at must be a finite"):
        pred.predict(_static(), made_at=math.inf)


def test_bad_parameters() -> None:
    for kwargs in ({"horizon": 0}, {"horizon": 2.5}, {"rate_hz": -1.0}, {"sigma_rate": -0.1}):
        with pytest.raises(ValueError, match=next(iter(kwargs))):
            ZeroVelocityPredictor(**kwargs)
    for kwargs in ({"window": 1}, {"window": 51}, {"max_speed": -1.0}, {"max_speed": math.nan}):
        with pytest.raises(ValueError, match=next(iter(kwargs))):
            ConstantVelocityPredictor(**kwargs)
    assert ConstantVelocityPredictor(max_speed=math.inf).max_speed == math.inf


def test_prepare_history_fills_gaps() -> None:
    h = _linear(np.array([0.3, 0.0, 0.0]))
    mask = np.ones((L, N_JOINTS), dtype=bool)
    mask[:5, HEAD] = False  # before the first observation: the first observed value
    mask[20:30, HEAD] = False  # in the middle: the last observed value before the gap
    mask[-3:, R_HAND] = False  # at the end: the last observed value
    h[~mask] = np.nan
    prep = prepare_history(h, mask, L)
    assert np.isfinite(prep.positions).all()
    np.testing.assert_array_equal(prep.positions[:5, HEAD], np.repeat(h[5:6, HEAD], 5, axis=0))
    np.testing.assert_array_equal(
        prep.positions[20:30, HEAD], np.repeat(h[19:20, HEAD], 10, axis=0)
    )
    np.testing.assert_array_equal(
        prep.positions[-3:, R_HAND], np.repeat(h[-4:-3, R_HAND], 3, axis=0)
    )
    expected_last = np.full(N_JOINTS, L - 1)
    expected_last[R_HAND] = L - 4
    np.testing.assert_array_equal(prep.last_valid, expected_last)
    np.testing.assert_array_equal(prep.mask, mask)


# ---------------------------------------------------------------------------------------------
# Zero velocity
# ---------------------------------------------------------------------------------------------


def test_zero_velocity_holds_last_frame() -> None:
    rng = np.random.default_rng(0)
    h = _static() + rng.normal(0.0, 0.01, (L, N_JOINTS, 3))
    pred = ZeroVelocityPredictor()
    out = pred.predict(h, made_at=1.5)
    assert out.mean.shape == (H, 9, 3) and out.sigma.shape == (H, 9, 3)
    np.testing.assert_array_equal(out.mean, np.repeat(h[-1:], H, axis=0))
    np.testing.assert_array_equal(out.sigma, 0.0)
    assert out.made_at == 1.5 and out.rate_hz == 30.0
    np.testing.assert_allclose(out.times[[0, -1]], [1.5 + 1 / 30, 1.5 + 50 / 30])
    again = pred.predict(h, made_at=1.5)
    np.testing.assert_array_equal(again.mean, out.mean)  # deterministic
    short = ZeroVelocityPredictor(horizon=5).predict(h)
    assert short.mean.shape == (5, 9, 3)


def test_zero_velocity_missing_joint_uses_last_valid_value() -> None:
    h = _linear(np.array([0.5, 0.0, 0.0]))
    mask = np.ones((L, N_JOINTS), dtype=bool)
    mask[-4:, L_HAND] = False
    h[-4:, L_HAND] = np.nan
    out = ZeroVelocityPredictor().predict(h, mask)
    np.testing.assert_array_equal(out.mean[:, L_HAND], np.repeat(h[-5:-4, L_HAND], H, axis=0))
    np.testing.assert_array_equal(out.mean[:, R_HAND], np.repeat(h[-1:, R_HAND], H, axis=0))


def test_sigma_grows_linearly() -> None:
    h = _static()
    mask = np.ones((L, N_JOINTS), dtype=bool)
    mask[-3:, HEAD] = False  # head last seen 3 frames before the last frame
    for pred in (ZeroVelocityPredictor(sigma_rate=0.3), ConstantVelocityPredictor(sigma_rate=0.3)):
        out = pred.predict(h, mask)
        ahead = np.arange(1, H + 1) / RATE
        np.testing.assert_allclose(out.sigma[:, R_HAND, :], 0.3 * ahead[:, None].repeat(3, 1))
        np.testing.assert_allclose(out.sigma[:, HEAD, 0], 0.3 * (ahead + 3 / RATE))
        np.testing.assert_allclose(out.point_sigma[:, R_HAND], math.sqrt(3) * 0.3 * ahead)
        assert (np.diff(out.point_sigma, axis=0) > 0).all()


# ---------------------------------------------------------------------------------------------
# Constant velocity
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("window", [2, 3, 10, 50])
def test_constant_velocity_extrapolates_linear_motion_exactly(window: int) -> None:
    rng = np.random.default_rng(1)
    velocity = rng.uniform(-0.5, 0.5, (N_JOINTS, 3))  # per-joint, below max_speed
    out = ConstantVelocityPredictor(window=window).predict(_linear(velocity), made_at=0.0)
    np.testing.assert_allclose(out.mean, _future(velocity), atol=1e-12)
    np.testing.assert_array_equal(out.sigma, 0.0)


def test_constant_velocity_noisy_linear_motion() -> None:
    rng = np.random.default_rng(2)
    velocity = np.array([0.4, -0.2, 0.1])
    noise = 0.002
    h = _linear(velocity) + rng.normal(0.0, noise, (L, N_JOINTS, 3))
    truth = _future(velocity)
    err = {
        w: np.linalg.norm(
            ConstantVelocityPredictor(window=w).predict(h).mean - truth, axis=-1
        ).mean()
        for w in (3, 20)
    }
    zero = np.linalg.norm(ZeroVelocityPredictor().predict(h).mean - truth, axis=-1).mean()
    assert err[20] < 0.02  # within 2 cm on average over 1.67 s of a 0.46 m/s motion
    assert err[20] < err[3] < zero


def test_constant_velocity_with_gaps_respects_frame_times() -> None:
    velocity = np.array([0.6, 0.0, -0.3])
    h = _linear(velocity)
    mask = np.ones((L, N_JOINTS), dtype=bool)
    mask[[-1, -3, -4], HEAD] = False  # the head's last 3 observations are frames -2, -5, -6
    mask[-2:, R_HAND] = False  # the right hand's last observation is 2 frames old
    h[~mask] = np.nan
    out = ConstantVelocityPredictor(window=3).predict(h, mask)
    np.testing.assert_allclose(out.mean, _future(velocity), atol=1e-12)


def test_constant_velocity_single_observation_is_held() -> None:
    h = _linear(np.array([0.5, 0.0, 0.0]))
    mask = np.ones((L, N_JOINTS), dtype=bool)
    mask[:-1, HEAD] = False  # only the last frame
    out = ConstantVelocityPredictor().predict(h, mask)
    np.testing.assert_array_equal(out.mean[:, HEAD], np.repeat(h[-1:, HEAD], H, axis=0))


def test_constant_velocity_speed_clipping() -> None:
    velocity = np.zeros((N_JOINTS, 3))
    velocity[L_HAND] = [6.0, 8.0, 0.0]  # 10 m/s: a tracking glitch
    velocity[R_HAND] = [0.0, 1.0, 0.0]  # 1 m/s: kept
    h = _linear(velocity)
    out = ConstantVelocityPredictor(max_speed=3.0).predict(h)
    step = np.diff(out.mean, axis=0)
    speed = np.linalg.norm(step, axis=-1) * RATE
    np.testing.assert_allclose(speed[:, L_HAND], 3.0)
    np.testing.assert_allclose(step[0, L_HAND] / np.linalg.norm(step[0, L_HAND]), [0.6, 0.8, 0.0])
    np.testing.assert_allclose(speed[:, R_HAND], 1.0)
    np.testing.assert_allclose(
        out.mean[0, L_HAND], STANDING[L_HAND] + np.array([0.6, 0.8, 0]) * 3.0 / RATE
    )
    unclipped = ConstantVelocityPredictor(max_speed=math.inf).predict(h)
    np.testing.assert_allclose(unclipped.mean, _future(velocity), atol=1e-12)
    still = ConstantVelocityPredictor(max_speed=0.0).predict(h)
    np.testing.assert_allclose(still.mean, np.repeat(h[-1:], H, axis=0), atol=1e-12)


# ---------------------------------------------------------------------------------------------
# PoseHistory
# ---------------------------------------------------------------------------------------------


def _pose(k: int, valid: np.ndarray | None = None, covered: bool = False) -> HumanPose:
    """Frame ``k``: the standing person shifted ``k`` mm along x, captured at ``k / 30`` s."""
    pos = STANDING + np.array([0.001 * k, 0.0, 0.0])
    return HumanPose(
        pos, np.ones(N_JOINTS, dtype=bool) if valid is None else valid, k / RATE, covered
    )


def test_history_padding_and_ring_order() -> None:
    hist = PoseHistory(length=5)
    assert hist.n_real == 0 and hist.last_time is None
    assert hist.push(_pose(0))
    assert hist.n_real == 1 and hist.last_time == 0.0
    np.testing.assert_array_equal(hist.array, np.repeat(_pose(0).positions[None], 5, axis=0))
    assert hist.mask.all()
    for k in range(1, 13):
        hist.push(_pose(k))
        assert hist.n_real == min(k + 1, 5)
        xs = hist.array[:, 0, 0] * 1000
        expected = np.maximum(np.arange(k - 4, k + 1), 0)
        np.testing.assert_allclose(xs, expected, atol=1e-9)
    assert hist.last_time == pytest.approx(12 / RATE)
    a = hist.array
    a[:] = 0.0  # a copy
    assert hist.array[-1, 0, 0] == pytest.approx(0.012)
    hist.reset()
    assert hist.n_real == 0 and hist.last_time is None


def test_history_skips_stale_frames() -> None:
    hist = PoseHistory(length=4)
    hist.push(_pose(3))
    before = hist.array
    assert not hist.push(_pose(3))  # the same frame again (observe() at every control tick)
    assert not hist.push(_pose(1))  # an older one
    np.testing.assert_array_equal(hist.array, before)
    assert hist.n_real == 1 and hist.last_time == pytest.approx(3 / RATE)


def test_history_missing_joints_and_covered_camera() -> None:
    hist = PoseHistory(length=4)
    hist.push(_pose(0))
    valid = np.ones(N_JOINTS, dtype=bool)
    valid[HEAD] = False
    hist.push(_pose(1, valid))
    hist.push(_pose(2, covered=True))
    a, m = hist.array, hist.mask
    np.testing.assert_array_equal(m[:, HEAD], [True, True, False, False])
    np.testing.assert_array_equal(m[:, R_HAND], [True, True, True, False])
    np.testing.assert_allclose(a[-2:, HEAD], np.repeat(_pose(0).positions[None, HEAD], 2, axis=0))
    np.testing.assert_allclose(a[-1, R_HAND], _pose(1).positions[R_HAND])  # held through the cover
    assert np.isfinite(a).all()
    out = ZeroVelocityPredictor(history_length=4).predict(a, m, made_at=hist.last_time or 0.0)
    np.testing.assert_allclose(out.mean[0, HEAD], _pose(0).positions[HEAD])
    np.testing.assert_allclose(out.mean[0, R_HAND], _pose(1).positions[R_HAND])


def test_history_first_frame_missing_joint() -> None:
    hist = PoseHistory(length=3)
    valid = np.ones(N_JOINTS, dtype=bool)
    valid[L_HAND] = False
    hist.push(_pose(0, valid))
    assert np.isnan(hist.array[:, L_HAND]).all() and not hist.mask[:, L_HAND].any()
    assert hist.mask[:, HEAD].all()  # padded frames of valid joints are valid
    with pytest.raises(ValueError, match="'left_hand' never valid"):
        ZeroVelocityPredictor(history_length=3).predict(hist.array, hist.mask)
    hist.push(_pose(1))
    out = ZeroVelocityPredictor(history_length=3).predict(hist.array, hist.mask)
    np.testing.assert_allclose(out.mean[0], _pose(1).positions)


def test_history_dropped_frames_keep_the_clock() -> None:
    hist = PoseHistory(length=6)
    hist.push(_pose(0))
    hist.push(_pose(1))
    hist.push(_pose(4))  # frames 2 and 3 were dropped
    assert hist.n_real == 5
    np.testing.assert_array_equal(hist.mask[:, 0], [True, True, True, False, False, True])
    np.testing.assert_allclose(hist.array[:, 0, 0] * 1000, [0, 0, 1, 1, 1, 4], atol=1e-9)
    # Constant velocity fitted on frames 0, 1, 4 of a 1 mm/frame motion (0.03 m/s) stays exact.
    out = ConstantVelocityPredictor(history_length=6).predict(hist.array, hist.mask)
    np.testing.assert_allclose(out.mean[:, 0, 0] * 1000, np.arange(5, 5 + H), atol=1e-9)
    hist.push(_pose(100))  # a long gap: only the new frame is valid
    assert hist.n_real == 6
    np.testing.assert_array_equal(hist.mask[:, 0], [False] * 5 + [True])


def test_history_from_a_perceived_source() -> None:
    frames = _linear(np.array([0.3, 0.0, 0.0]), n=120)
    source = PerceivedHuman(ArrayHuman(frames), joint_loss_rate=0.2, drop_rate=0.2)
    source.reset(seed=3)
    hist = PoseHistory()
    pred = ZeroVelocityPredictor()
    made = 0
    for tick in range(4000):  # 1 kHz control ticks for 4 s
        if hist.push(source.observe(tick / 1000.0)):
            if all(hist.mask[:, j].any() for j in range(N_JOINTS)):
                out = pred.predict(hist.array, hist.mask, made_at=hist.last_time or 0.0)
                assert out.made_at == hist.last_time
                made += 1
    assert 60 < made <= 120
    # Slot i holds frame last - (49 - i) wherever the mask says observed: dropped frames kept
    # the 30 Hz clock.
    last = round((hist.last_time or 0.0) * RATE)
    assert last >= 110
    ks = last - (L - 1) + np.arange(L)
    m = hist.mask
    np.testing.assert_array_equal(hist.array[m], frames[ks][m])
    assert 0.5 < m.mean() < 0.8  # about 0.8 delivered x 0.8 joints kept


# ---------------------------------------------------------------------------------------------
# The real data (HRI_GYM_DATA; CI points it at ../shared/data/human_motion)
# ---------------------------------------------------------------------------------------------

_REAL = os.environ.get("HRI_GYM_DATA")


def _horizon_errors(pred: Predictor, clips: list[np.ndarray], stride: int) -> np.ndarray:
    """``(N, H)`` mean per-joint error (m) of each window's forecast frames."""
    errs = []
    for pos in clips:
        for s in range(L, len(pos) - H + 1, stride):
            out = pred.predict(pos[s - L : s])
            errs.append(np.linalg.norm(out.mean - pos[s : s + H], axis=-1).mean(axis=-1))
    return np.asarray(errs)


@pytest.mark.skipif(
    not _REAL or not Path(_REAL).is_dir(),
    reason="real human-motion data absent: set HRI_GYM_DATA to a folder with buetepage_data4/",
)
def test_real_buetepage_baseline_errors() -> None:
    from hri_gym.humans.datasets import list_clips, load_clip

    names = [
        n for n in list_clips(dataset="buetepage") if re.search(r"/pair_[1-4]_rec_0_user_1$", n)
    ][::2]
    assert len(names) >= 4
    clips = [load_clip(n).positions for n in names]
    zero = _horizon_errors(ZeroVelocityPredictor(), clips, stride=5) * 1000
    const = _horizon_errors(ConstantVelocityPredictor(window=3), clips, stride=5) * 1000
    print(
        f"\n{len(names)} clips, {len(zero)} windows: zero velocity {zero.mean():.1f} mm, "
        f"constant velocity (window 3) {const.mean():.1f} mm (mean per-joint error over 50 frames)"
    )
    assert 30.0 < zero.mean() < 150.0
    assert (np.diff(zero.mean(axis=0)) > -2.0).all()  # error grows with time ahead (roughly)
    assert const.mean() > zero.mean()
