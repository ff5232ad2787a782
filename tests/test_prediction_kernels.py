"""The per-camera-frame forecast's compiled kernels (hri_gym.humans.prediction.kernels) give
their numpy versions' numbers to the bit: windows with gaps, stale joints, lost shoulders and
batches, through the predictors' public calls."""

from __future__ import annotations

import numpy as np
import pytest

from hri_gym.humans.prediction import (
    ConstantVelocityPredictor,
    ZeroVelocityPredictor,
    kernels,
    pretrained,
)
from hri_gym.humans.prediction import representation as rep
from hri_gym.humans.prediction.base import prepare_history


def _window(rng: np.random.Generator, batch: int, drop: float) -> tuple[np.ndarray, np.ndarray]:
    """``batch`` random-walk windows near the robot and their masks (frame 0 always observed)."""
    start = rng.normal(size=(batch, 1, 9, 3)) * 0.3 + np.array([1.5, 0.0, 0.3])
    pos = start + np.cumsum(rng.normal(size=(batch, 50, 9, 3)) * 0.01, axis=1)
    valid = rng.random((batch, 50, 9)) > drop
    valid[:, 0] = True
    return pos, valid


@pytest.mark.parametrize("drop", [0.0, 0.1, 0.6])
def test_constant_velocity_matches_its_numpy(drop: float) -> None:
    rng = np.random.default_rng(0)
    for trial in range(60):
        predictor = ConstantVelocityPredictor(
            window=(2, 3, 5)[trial % 3], sigma_rate=(0.0, 0.1)[trial % 2], max_speed=(3.0, 0.2, np.inf)[trial % 3]
        )
        pos, valid = _window(rng, 1, drop)
        got = predictor.predict(pos[0], valid[0], made_at=1.0)
        want = predictor.predict_reference(pos[0], valid[0], made_at=1.0)
        np.testing.assert_array_equal(got.mean, want.mean)
        np.testing.assert_array_equal(got.sigma, want.sigma)


def test_zero_velocity_sigma_matches_its_numpy() -> None:
    rng = np.random.default_rng(1)
    predictor = ZeroVelocityPredictor(sigma_rate=0.3)
    pos, valid = _window(rng, 1, 0.5)
    prepared = prepare_history(pos[0], valid[0], predictor.history_length)
    np.testing.assert_array_equal(predictor._sigma(prepared), predictor._sigma_reference(prepared))
    assert predictor._sigma(prepared).max() > 0


def test_history_status_names_the_first_problem() -> None:
    pos, valid = _window(np.random.default_rng(2), 1, 0.0)
    pos, valid = pos[0], valid[0]
    assert kernels.history_status(pos, valid) == kernels.HISTORY_COMPLETE
    gaps = valid.copy()
    gaps[5, 2] = False
    assert kernels.history_status(pos, gaps) == kernels.HISTORY_GAPS
    unseen = valid.copy()
    unseen[:, 4] = False
    assert kernels.history_status(pos, unseen) == kernels.HISTORY_UNSEEN_JOINT
    bad = pos.copy()
    bad[7, 1, 0] = np.nan
    unseen_and_bad = unseen.copy()
    assert kernels.history_status(bad, unseen_and_bad) == kernels.HISTORY_BAD_ENTRY  # numpy's order
    bad_hidden = valid.copy()
    bad_hidden[7, 1] = False
    assert kernels.history_status(bad, bad_hidden) == kernels.HISTORY_GAPS
    with pytest.raises(ValueError, match="NaN or infinite position marked valid"):
        prepare_history(bad, valid, 50)
    with pytest.raises(ValueError, match="never valid"):
        prepare_history(pos, unseen, 50)


def test_all_finite_matches_numpy_on_small_and_large_arrays() -> None:
    """The one finite check (hri_gym.validation.all_finite): plain floats for a few values, a
    compiled pass for a forecast's arrays, numpy's answer either way."""
    from hri_gym.validation import all_finite

    rng = np.random.default_rng(3)
    for shape in ((7,), (4, 9, 3), (50, 9)):
        values = rng.normal(size=shape)
        assert all_finite(values) and not all_finite(values, nonnegative=True)
        assert all_finite(np.abs(values), nonnegative=True)
        for bad in (np.nan, np.inf, -np.inf):
            broken = values.copy()
            broken.flat[-1] = bad
            assert not all_finite(broken)
            assert not all_finite(broken[..., ::-1])  # strided views too
    assert all_finite(np.arange(40)) and not all_finite(-np.arange(40), nonnegative=True)


def test_heading_matches_estimate_heading() -> None:
    from hri_gym.humans.skeleton import L_SHOULDER, R_SHOULDER

    rng = np.random.default_rng(4)
    for drop in (0.0, 0.5, 0.97):
        pos, valid = _window(rng, 40, drop)
        valid[::5, :, L_SHOULDER] = False  # no heading
        pos[1::7, :, R_SHOULDER, :2] = pos[1::7, :, L_SHOULDER, :2] + 0.01  # too narrow
        yaw, ok = np.empty(40), np.empty(40, bool)
        kernels.heading(pos, valid, L_SHOULDER, R_SHOULDER, rep.HEADING_FRAMES, rep.MIN_SHOULDER_WIDTH, yaw, ok)
        want_yaw, want_ok = rep.estimate_heading(pos, valid)
        np.testing.assert_array_equal(yaw, want_yaw)
        np.testing.assert_array_equal(ok, want_ok)
        assert ok.any() and not ok.all()


@pytest.mark.parametrize("batch", [1, 6])
def test_motion_mlp_matches_its_numpy(batch: int) -> None:
    """Every output of the compiled forecast, fallbacks (stale joints, lost shoulders) included."""
    predictor = pretrained()
    rng = np.random.default_rng(5)
    for drop in (0.0, 0.3, 0.9):
        pos, valid = _window(rng, batch, drop)
        valid[0, -20:, 0] = False  # a joint staler than max_stale_frames: the fallback
        filled = [prepare_history(p, v, predictor.history_length) for p, v in zip(pos, valid, strict=True)]
        positions, masks = np.stack([f.positions for f in filled]), np.stack([f.mask for f in filled])
        got = predictor.forecast_batch(positions, masks)
        want = predictor.forecast_batch(positions, masks, compiled=False)
        for name, a, b in zip(got._fields, got, want, strict=True):
            np.testing.assert_array_equal(a, b, err_msg=name)
        assert not got.ok[0]
        assert batch == 1 or got.ok.any()


def test_point_sigma_is_its_numpy_and_einsums_norm() -> None:
    from hri_gym.humans.prediction.base import Prediction

    rng = np.random.default_rng(4)
    for i in range(200):
        sigma = np.abs(rng.normal(0.0, 10.0 ** rng.uniform(-5, 1), (50, 9, 3)))
        if i % 3 == 0:  # the baselines' sigma: the same on every axis
            sigma[..., 1:] = sigma[..., :1]
        sigma[0, 0] = 0.0
        p = Prediction(np.zeros((50, 9, 3)), sigma, 30.0, 0.0)
        np.testing.assert_array_equal(p.point_sigma, p.point_sigma_reference())
        # einsum's own norm to 1 ulp (to the bit where numpy sums in this order, as on x86-64)
        np.testing.assert_array_max_ulp(p.point_sigma, np.sqrt(np.einsum("hjc,hjc->hj", sigma, sigma)), maxulp=1)
        assert not p.point_sigma.flags.writeable
