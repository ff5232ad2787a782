"""The motion MLP predictor (numpy run time), its training (torch), the damped prior and the folds."""

from __future__ import annotations

import itertools
import math
import os
from pathlib import Path

import numpy as np
import pytest
from people import STANDING, walking_person

from hri_gym.humans import prediction as hp
from hri_gym.humans.datasets import Recording
from hri_gym.humans.prediction import folds as fl
from hri_gym.humans.prediction import representation as rep
from hri_gym.humans.prediction.damped import DampedVelocityPredictor, damped_gain, fit_tau
from hri_gym.humans.prediction.mlp_net import (
    MEAN_DCT,
    SIGMA_DCT,
    MLPWeights,
    body_inputs,
    dct_basis,
    mirror_points,
    n_inputs,
)
from hri_gym.humans.prediction.mlp_predictor import (
    MLPCalibration,
    MotionMLPPredictor,
    MotionPrediction,
)
from hri_gym.humans.skeleton import L_HAND, L_SHOULDER, N_JOINTS, R_SHOULDER

DATA = os.environ.get("HRI_GYM_DATA")
needs_data = pytest.mark.skipif(
    not (DATA and (Path(DATA) / "buetepage_data4").is_dir() and (Path(DATA) / "thumm_vicon").is_dir()),
    reason="needs the recorded data (HRI_GYM_DATA with buetepage_data4/ and thumm_vicon/)",
)
F = n_inputs()
OUT = (MEAN_DCT + SIGMA_DCT) * 27


def _random_weights(seed: int = 0, hidden: int = 32, tau: float = 4.0) -> MLPWeights:
    rng = np.random.default_rng(seed)
    sizes = [F, hidden, hidden, OUT]
    layers = tuple((0.05 * rng.standard_normal((a, b)), 0.01 * rng.standard_normal(b)) for a, b in itertools.pairwise(sizes))
    return MLPWeights(layers, np.zeros(F), np.full(F, 0.05), tau)


@pytest.fixture(scope="module")
def random_predictor() -> MotionMLPPredictor:
    h = 50
    cal = MLPCalibration(np.full((h, N_JOINTS), 1.5), np.linspace(0.01, 0.3, h)[:, None].repeat(N_JOINTS, 1))
    return MotionMLPPredictor(_random_weights(), cal)


def _moving(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    walk = 0.01 * rng.standard_normal((50, N_JOINTS, 3)).cumsum(axis=0)
    return STANDING[None] + np.array([1.0, 0.3, -0.8]) + walk


# ---------------------------------------------------------------------------------------------
# Representation and augmentation
# ---------------------------------------------------------------------------------------------


def test_mirror_is_its_own_inverse_and_swaps_sides() -> None:
    x = np.random.default_rng(1).standard_normal((4, 7, N_JOINTS, 3))
    m = mirror_points(x)
    np.testing.assert_array_equal(mirror_points(m), x)
    np.testing.assert_array_equal(m[..., L_SHOULDER, 1], -x[..., R_SHOULDER, 1])
    np.testing.assert_array_equal(m[..., L_SHOULDER, [0, 2]], x[..., R_SHOULDER, [0, 2]])
    assert not np.array_equal(m, x)


def test_dct_basis_is_orthonormal() -> None:
    b = dct_basis(50, 12)
    np.testing.assert_allclose(b.T @ b, np.eye(12), atol=1e-12)


def test_time_scaling_keeps_a_straight_line_straight_and_changes_its_speed() -> None:
    pos = walking_person(0.0, 3.0, 10.0)  # 0.3 m/s for 10 s
    valid = np.ones(pos.shape[:2], bool)
    valid[40, L_HAND] = False
    rec = Recording("thumm/Task/1", np.where(valid[..., None], pos, np.nan), valid)
    fast = fl.time_scaled(rec, 1.25)
    assert fast.n_frames == math.ceil((rec.n_frames - 1) / 1.25)
    speed = np.diff(fast.positions[:, 0, 0]) * 30.0
    np.testing.assert_allclose(speed, 0.3 * 1.25, atol=1e-9)
    assert not fast.valid[32, L_HAND] and fast.valid[:, 0].all()  # the gap travels with its frames
    assert fl.group_of(fast.name.split("@")[0]) == "thumm/Task"
    with pytest.raises(ValueError, match="time factor"):
        fl.time_scaled(rec, 0.0)


def test_fold_groups_hold_out_a_task_and_a_pair_never_trained_on() -> None:
    seen_tasks, seen_pairs = set(), set()
    for k in range(fl.N_FOLDS):
        g = fl.fold_groups(k)
        assert not set(g["test"]) & set(g["val"])
        seen_tasks.add(g["test"][0])
        if k < len(fl.PAIRS):
            seen_pairs.add(g["test"][1])
    assert len(seen_tasks) == len(fl.TASKS) and len(seen_pairs) == len(fl.PAIRS)
    assert fl.group_of("buetepage/waving/pair_3_rec_1_user_2") == "buetepage/pair_3"
    with pytest.raises(ValueError, match="neither"):
        fl.group_of("other/clip")
    with pytest.raises(ValueError, match="fold must be"):
        fl.fold_groups(8)


# ---------------------------------------------------------------------------------------------
# Damped constant velocity
# ---------------------------------------------------------------------------------------------


def test_damped_velocity_follows_its_formula_and_holds_unobserved_joints() -> None:
    hist = walking_person(0.0, 49 * 0.02, 49 / 30.0)  # 0.02 m per frame along x
    mask = np.ones((50, N_JOINTS), bool)
    mask[-1, L_HAND] = False
    out = DampedVelocityPredictor(tau_frames=5.0).predict(hist, mask, made_at=1.0)
    k = np.arange(1, 51)
    np.testing.assert_allclose(out.mean[:, 0, 0], hist[-1, 0, 0] + 0.02 * 5.0 * (1 - np.exp(-k / 5.0)))
    np.testing.assert_allclose(out.mean[:, L_HAND], np.repeat(hist[-2, L_HAND][None], 50, 0))
    assert out.made_at == 1.0 and not out.sigma.any()
    np.testing.assert_array_equal(damped_gain(5, 0.0), 0.0)
    with pytest.raises(ValueError, match="tau_frames"):
        DampedVelocityPredictor(tau_frames=0.0)


def test_fit_tau_prefers_a_long_time_constant_for_steady_motion() -> None:
    x = walking_person(0.0, 99 * 0.01, 99 / 30.0)[None]
    hist, fut = x[:, :50], x[:, 50:]
    assert fit_tau(hist, fut, np.ones(fut.shape[:3], bool)) == 50.0
    still = np.repeat(x[:, 49:50], 50, axis=1)
    assert fit_tau(hist, still, np.ones(fut.shape[:3], bool)) == 1.0


# ---------------------------------------------------------------------------------------------
# The predictor: shapes, masks, fallbacks, frames
# ---------------------------------------------------------------------------------------------


def test_shapes_and_the_faded_offset(random_predictor: MotionMLPPredictor) -> None:
    out = random_predictor.predict(_moving(), made_at=2.0)
    assert isinstance(out, MotionPrediction) and isinstance(out, hp.Prediction)
    assert out.mean.shape == out.sigma.shape == (50, N_JOINTS, 3)
    assert not out.fallback and out.fallback_reason == "" and out.made_at == 2.0
    assert (out.sigma > 0).all()
    fc = random_predictor.forecast_batch(_moving()[None])
    gap_raw = np.linalg.norm(fc.raw_mean[0, 0] - fc.last[0], axis=-1)
    gap = np.linalg.norm(fc.mean[0, 0] - fc.last[0], axis=-1)
    np.testing.assert_allclose(gap, 0.05 * gap_raw, rtol=1e-9)  # alpha = 0.95
    np.testing.assert_allclose(fc.sigma, fc.raw_sigma * 1.5)
    assert isinstance(random_predictor, hp.Predictor)


def test_batch_matches_single_predictions(random_predictor: MotionMLPPredictor) -> None:
    hs = np.stack([_moving(s) for s in range(3)])
    fc = random_predictor.forecast_batch(hs)
    for i in range(3):
        np.testing.assert_allclose(random_predictor.predict(hs[i]).mean, fc.mean[i], atol=1e-6)  # float32 network


def test_rotating_and_moving_the_world_moves_the_forecast(random_predictor: MotionMLPPredictor) -> None:
    h = _moving(2)
    a, shift = 1.1, np.array([0.5, -2.0, 0.1])
    moved = rep.rotate_z(h, np.float64(a)) + shift
    p0, p1 = random_predictor.predict(h), random_predictor.predict(moved)
    np.testing.assert_allclose(p1.mean, rep.rotate_z(p0.mean, np.float64(a)) + shift, atol=1e-5)
    # Per-axis sigma rotates with the body's axes; the point sigma doesn't depend on the heading.
    np.testing.assert_allclose(p1.point_sigma, p0.point_sigma, rtol=1e-5)


def test_missing_joints_are_filled(random_predictor: MotionMLPPredictor) -> None:
    h = _moving(3)
    mask = np.ones((50, N_JOINTS), bool)
    mask[-5:, L_HAND] = False
    h_nan = h.copy()
    h_nan[-5:, L_HAND] = np.nan
    out = random_predictor.predict(h_nan, mask)
    filled = h.copy()
    filled[-5:, L_HAND] = h[-6, L_HAND]
    np.testing.assert_allclose(out.mean, random_predictor.predict(filled).mean)
    assert not out.fallback


def test_fallbacks_to_zero_velocity_with_a_flag_and_a_reason(random_predictor: MotionMLPPredictor) -> None:
    h = _moving(4)
    mask = np.ones((50, N_JOINTS), bool)
    mask[-20:, L_HAND] = False
    out = random_predictor.predict(h, mask)
    assert out.fallback and "'left_hand' not observed in the last 20 frames" in out.fallback_reason
    np.testing.assert_allclose(out.mean[:, L_HAND], np.repeat(h[-21, L_HAND][None], 50, 0))
    np.testing.assert_allclose(out.mean[:, 0], np.repeat(h[-1, 0][None], 50, 0))
    zv = random_predictor.calibration.zero_velocity_sigma
    np.testing.assert_allclose(out.sigma[:10, L_HAND, 0], zv[20:30, L_HAND])  # shifted by staleness
    assert out.sigma[-1, L_HAND, 0] > zv[-1, L_HAND]  # beyond the horizon it keeps growing
    narrow = h.copy()
    narrow[:, R_SHOULDER] = narrow[:, L_SHOULDER] + [0.0, 0.01, 0.0]
    out = random_predictor.predict(narrow)
    assert out.fallback and "heading" in out.fallback_reason
    assert random_predictor.fallback_reason(h, np.ones((50, N_JOINTS), bool)) == ""
    # A batch mixing both: each window gets what it would get alone.
    full = np.ones((50, N_JOINTS), bool)
    fc = random_predictor.forecast_batch(np.stack([h, h]), np.stack([full, mask]))
    assert fc.ok.tolist() == [True, False]
    np.testing.assert_allclose(fc.mean[0], random_predictor.predict(h).mean, atol=1e-6)
    np.testing.assert_allclose(fc.sigma[1], random_predictor.predict(h, mask).sigma)


def test_bad_input_is_a_clear_error(random_predictor: MotionMLPPredictor) -> None:
    with pytest.raises(ValueError, match=r"history must have shape \(50, 9, 3\)"):
        random_predictor.predict(np.zeros((49, N_JOINTS, 3)))
    h = _moving()
    h[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite position marked valid"):
        random_predictor.predict(h)
    mask = np.ones((50, N_JOINTS), bool)
    mask[:, 2] = False
    with pytest.raises(ValueError, match="never valid"):
        random_predictor.predict(_moving(), mask)
    with pytest.raises(ValueError, match="made_at"):
        random_predictor.predict(_moving(), made_at=math.inf)
    with pytest.raises(ValueError, match=r"positions must have shape \(B, 50, 9, 3\)"):
        random_predictor.forecast_batch(np.zeros((50, N_JOINTS, 3)))
    with pytest.raises(ValueError, match="valid must have shape"):
        random_predictor.forecast_batch(_moving()[None], np.ones((1, 50, 8), bool))


def test_weights_and_calibration_are_checked(tmp_path: Path) -> None:
    w = _random_weights()
    with pytest.raises(ValueError, match="first layer must take"):
        MLPWeights(w.layers[1:], w.input_mean, w.input_std, 3.0)
    with pytest.raises(ValueError, match="std > 0"):
        MLPWeights(w.layers, w.input_mean, np.zeros(F), 3.0)
    with pytest.raises(ValueError, match=r"MLPCalibration\.scale"):
        MLPCalibration(-np.ones((50, N_JOINTS)), np.zeros((50, N_JOINTS)))
    cal = MLPCalibration(np.full((50, N_JOINTS), 2.0), np.full((50, N_JOINTS), 0.1))
    (tmp_path / "m").mkdir()
    w.save(tmp_path / "m" / "motion_mlp.npz", {"scale": cal.scale, "zero_velocity_sigma": cal.zero_velocity_sigma})
    back = MotionMLPPredictor.from_dir(tmp_path / "m")
    np.testing.assert_array_equal(back.calibration.scale, cal.scale)
    h = _moving()
    np.testing.assert_allclose(back.predict(h).mean, MotionMLPPredictor(w, cal).predict(h).mean, atol=1e-12)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a motion-MLP weights file"):
        MotionMLPPredictor.load(tmp_path / "bad.npz")
    with pytest.raises(FileNotFoundError, match=r"motion_mlp\.npz"):
        MotionMLPPredictor.from_dir(tmp_path)


# ---------------------------------------------------------------------------------------------
# The shipped weights
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def shipped() -> MotionMLPPredictor:
    return hp.pretrained()


def test_pretrained_is_the_motion_mlp_with_its_record(shipped: MotionMLPPredictor) -> None:
    assert isinstance(shipped, MotionMLPPredictor)
    rec = shipped.record
    assert rec["format"] == "hri_gym.motion_mlp_record/1" and rec["fold"] is None
    assert not set(rec["val_recordings"]) & set(rec["train_recordings"])
    assert (shipped.calibration.scale > 0).all() and (shipped.calibration.zero_velocity_sigma[1:] > 0).all()
    folder = Path(hp.__file__).parent.parent.parent / "data" / "motion_mlp"
    assert sum(f.stat().st_size for f in folder.iterdir()) < 3e6


def test_shipped_weights_predict_a_static_person_static(shipped: MotionMLPPredictor) -> None:
    body = STANDING + np.array([1.2, 0.3, -0.8])
    rng = np.random.default_rng(0)
    for noise in (0.0, 0.002):
        history = body[None] + noise * rng.standard_normal((50, N_JOINTS, 3))
        out = shipped.predict(history, made_at=3.0)
        assert not out.fallback
        drift = np.linalg.norm(out.mean - history[-1], axis=-1)
        assert drift.max() < 0.03, drift.max()  # every joint within 3 cm over 1.67 s
        assert drift[0].max() < 0.005  # frame 1 starts at the last observed pose


def test_shipped_weights_predict_a_walking_person_along_their_path(shipped: MotionMLPPredictor) -> None:
    # STANDING faces -x; the person walks forward (towards -x) at 1 m/s.
    path = walking_person(2.0, 2.0 - 99 / 30.0, 99 / 30.0)
    out = shipped.predict(path[:50])
    assert not out.fallback
    step = out.mean[:, 0] - path[49, 0]  # torso travel from the last observed frame
    ahead = -step[:, 0]
    assert (np.maximum.accumulate(ahead) - ahead).max() < 0.01  # doesn't turn back (1 cm wiggle)
    # Keeps going forward, though slower than it walked: the training data holds little steady
    # walking, so the network expects a walker to slow down (about 0.3 m in 1.67 s at 1 m/s).
    assert 0.1 < ahead[-1] < 50 / 30 * 1.2
    assert np.abs(step[:, 1]).max() < 0.05 and np.abs(step[:, 2]).max() < 0.05  # along its path
    err = np.linalg.norm(out.mean - path[50:], axis=-1).mean()
    zv = np.linalg.norm(path[49][None] - path[50:], axis=-1).mean()
    assert err < zv


# ---------------------------------------------------------------------------------------------
# Training (torch)
# ---------------------------------------------------------------------------------------------


def test_torch_and_numpy_forecasts_agree_to_1e5() -> None:
    torch = pytest.importorskip("torch")
    from hri_gym.humans.prediction.mlp_train import TorchMLP

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    model = TorchMLP(48, 2, rng.normal(0, 0.01, F), np.full(F, 0.05), tau=3.0).eval()
    with torch.no_grad():
        for p in model.layers[-1].parameters():
            p.normal_(0, 0.05)
    pred = MotionMLPPredictor(model.export())
    hs = np.stack([_moving(s) for s in range(4)])
    yaw, _ = rep.estimate_heading(hs, np.ones(hs.shape[:3], bool))
    inputs, vel, last = body_inputs(hs, yaw)
    with torch.no_grad():
        disp, log_s = model(torch.tensor(inputs, dtype=torch.float32), torch.tensor(vel, dtype=torch.float32))
    body = last[:, None] + disp.numpy().astype(float)
    world = rep.rotate_z(body, yaw) + hs[:, -1, 0][:, None, None]
    fc = pred.forecast_batch(hs)
    np.testing.assert_allclose(fc.raw_mean, world, atol=1e-5)
    sig = 0.1 * np.exp(log_s.numpy().astype(float))
    np.testing.assert_allclose(fc.raw_sigma[..., 2], sig[..., 2], rtol=1e-5)


def test_the_shipped_weights_match_the_same_network_in_torch(shipped: MotionMLPPredictor) -> None:
    torch = pytest.importorskip("torch")
    from hri_gym.humans.prediction.mlp_train import TorchMLP

    w = shipped.weights
    model = TorchMLP(w.layers[0][0].shape[1], len(w.layers) - 1, w.input_mean, w.input_std, w.tau_frames,
                     history_dct=w.history_dct).eval()
    with torch.no_grad():
        for lin, (wt, b) in zip(model.linears, w.layers, strict=True):
            lin.weight.copy_(torch.from_numpy(wt.T.copy()))
            lin.bias.copy_(torch.from_numpy(b))
    hs = np.stack([_moving(s) for s in range(8)])
    yaw, _ = rep.estimate_heading(hs, np.ones(hs.shape[:3], bool))
    inputs, vel, last = body_inputs(hs, yaw, w.history_dct)
    with torch.no_grad():
        disp, _ = model(torch.tensor(inputs, dtype=torch.float32), torch.tensor(vel, dtype=torch.float32))
    world = rep.rotate_z(last[:, None] + disp.numpy().astype(float), yaw) + hs[:, -1, 0][:, None, None]
    np.testing.assert_allclose(shipped.forecast_batch(hs).raw_mean, world, atol=1e-5)


def test_the_augmentation_is_consistent_and_mirroring_twice_is_identity() -> None:
    torch = pytest.importorskip("torch")
    from hri_gym.humans.prediction.mlp_train import augment

    rng = np.random.default_rng(0)
    x = torch.tensor(rng.standard_normal((6, 15, N_JOINTS, 3)), dtype=torch.float32)
    v = torch.tensor(rng.standard_normal((6, N_JOINTS, 3)), dtype=torch.float32)
    t = torch.tensor(rng.standard_normal((6, 50, N_JOINTS, 3)), dtype=torch.float32)
    m = torch.tensor(rng.random((6, 50, N_JOINTS)) < 0.8)
    gen = torch.Generator().manual_seed(0)
    out = augment(x, v, t, m, gen, mirror=True, rotate=0.0)
    flipped = [not torch.equal(a, b) for a, b in zip(out[0], x, strict=True)]
    assert any(flipped) and not all(flipped)
    np.testing.assert_array_equal(mirror_points(out[0][flipped.index(True)].numpy()), x[flipped.index(True)].numpy())
    gen = torch.Generator().manual_seed(0)
    again = augment(*out, gen, mirror=True, rotate=0.0)  # the same draws mirror the same windows back
    for a, b in zip(again, (x, v, t, m), strict=True):
        assert torch.equal(a, b)
    rot = augment(x, v, t, m, torch.Generator().manual_seed(0), mirror=False, rotate=0.5)
    np.testing.assert_allclose(torch.linalg.norm(rot[0][..., :2], dim=-1), torch.linalg.norm(x[..., :2], dim=-1), rtol=1e-5)


def test_a_few_training_steps_lower_the_loss() -> None:
    torch = pytest.importorskip("torch")
    from hri_gym.humans.prediction.mlp_train import MLPTrainOptions, TorchMLP, fit, loss_terms

    torch.manual_seed(0)
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    n = 256
    hs = np.stack([_moving(s) for s in range(n)]) + rng.uniform(-0.02, 0.02, (n, 1, 1, 3)) * np.arange(50)[None, :, None, None]

    yaw, _ = rep.estimate_heading(hs, np.ones(hs.shape[:3], bool))
    inputs, vel, _ = body_inputs(hs, yaw)
    target = (np.arange(1, 51)[None, :, None, None] * vel[:, None]).astype(np.float32)  # keeps going
    data = {"inputs": inputs.astype(np.float32), "velocity": vel.astype(np.float32), "target": target,
            "mask": np.ones((n, 50, N_JOINTS), bool)}
    flat = data["inputs"].reshape(n, -1)
    model = TorchMLP(32, 2, flat.mean(0), np.maximum(flat.std(0), 1e-3), tau=2.0)
    tensors = [torch.from_numpy(data[k]) for k in ("inputs", "velocity", "target", "mask")]
    with torch.no_grad():
        before = float(loss_terms(model, *tensors)[0])
    opt = MLPTrainOptions(epochs=6, batch_size=32, patience=10, lr=1e-2, mirror=True, rotate=0.3)
    history = fit(model, data, data, opt, log=open(os.devnull, "w"))
    with torch.no_grad():
        after = float(loss_terms(model, *tensors)[0])
    assert len(history) == 6 and after < 0.8 * before, (before, after)


# ---------------------------------------------------------------------------------------------
# With the data
# ---------------------------------------------------------------------------------------------


@pytest.mark.slow
@needs_data
def test_prepare_and_score_a_fold_on_the_data() -> None:
    from hri_gym.humans.prediction.generalisation import Tally, score_fold
    from hri_gym.humans.prediction.motion_data import load_split

    recs = load_split(test=(), val=())["train"]
    g = fl.fold_groups(6)
    split = fl.split_recordings(recs, g["test"], g["val"])
    assert {fl.group_of(r.name) for r in split["test"]} == set(g["test"])
    assert not {fl.group_of(r.name) for r in split["train"]} & set(g["test"] + g["val"])
    tally = Tally()
    score_fold(6, recs, None, tally, "test", stride=25)
    s = tally.summary()
    assert set(s) == {"thumm"}  # fold 6's pair is scored in fold 1
    zv = s["thumm"]["predictors"]["zero velocity"]
    assert zv["ratio_to_zero_velocity"] == 1.0 and zv["first_frame_gap_mm"] == 0.0
    assert 0 < zv["0.2s"] < zv["1.66s"]


@pytest.mark.slow
@needs_data
def test_the_generalisation_command_writes_its_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from hri_gym.humans.prediction import generalisation

    out = tmp_path / "g.json"
    assert generalisation.main(["--folds", "6", "--stride", "40", "--json", str(out)]) == 0
    assert "| zero velocity |" in capsys.readouterr().out
    data = __import__("json").loads(out.read_text())
    assert data["summary"]["thumm"]["folds"][0]["fold"] == 6 and data["fold_groups"]["6"]["test"][0] == "thumm/RobotHandball"
