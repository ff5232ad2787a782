"""The two VAEs, their loss, weights files, training loop and the `VAEPredictor` (random weights)."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest
from people import STANDING

torch = pytest.importorskip("torch")
torch.set_num_threads(1)  # small models: one thread is fastest, and the machine is shared

from hri_gym.humans.prediction import Prediction, Predictor  # noqa: E402
from hri_gym.humans.prediction import train as tr  # noqa: E402
from hri_gym.humans.prediction import vae_fit as vf  # noqa: E402
from hri_gym.humans.prediction.vae import (  # noqa: E402
    PoseVAE,
    VAEConfig,
    WeightsError,
    load_weights,
    save_weights,
    vae_loss,
)
from hri_gym.humans.prediction.vae_predictor import (  # noqa: E402
    SigmaCalibration,
    VAEPrediction,
    VAEPredictor,
)
from hri_gym.humans.skeleton import L_ELBOW, L_HAND, N_JOINTS  # noqa: E402

TINY = VAEConfig(frames_in=10, frames_out=10, points=2, encoder=(64, 32), latent=8,
                 transitioner=(16,), decoder=(32, 64))


def _linear_shapes(model: torch.nn.Module) -> list[tuple[int, int]]:
    return [(m.in_features, m.out_features) for m in model.modules() if isinstance(m, torch.nn.Linear)]


def test_thesis_sizes() -> None:
    limbs = PoseVAE(VAEConfig.limbs())
    assert _linear_shapes(limbs.encoder) == [(1200, 1500), (1500, 500)]
    assert (limbs.enc_mu.in_features, limbs.enc_mu.out_features) == (500, 50)
    assert _linear_shapes(limbs.transitioner) == [(50, 100)]
    assert (limbs.trans_mu.out_features) == 50
    assert _linear_shapes(limbs.decoder) == [(50, 500), (500, 1500)]
    assert limbs.dec_mean.out_features == 1200 and limbs.dec_log_sigma is not None
    assert limbs.dec_log_sigma.out_features == 1200
    torso = PoseVAE(VAEConfig.torso())
    assert _linear_shapes(torso.encoder) == [(150, 200), (200, 100)]
    assert torso.enc_mu.out_features == 20
    assert _linear_shapes(torso.transitioner) == [(20, 40)]
    assert _linear_shapes(torso.decoder) == [(20, 100), (100, 200)]
    assert torso.dec_mean.out_features == 150 and torso.dec_log_sigma is None


def test_forward_shapes_and_bad_input() -> None:
    m = PoseVAE(VAEConfig.limbs())
    out = m(torch.zeros(3, 1200))
    assert out.mean.shape == (3, 1200) and out.log_sigma is not None
    assert out.log_sigma.shape == (3, 1200) and out.kl.shape == (3,)
    mean, sigma = m.predict(torch.zeros(2, 1200))
    assert mean.shape == (2, 1200) and sigma is not None and (sigma > 0).all()
    t = PoseVAE(VAEConfig.torso())
    out = t(torch.zeros(1, 150))
    assert out.log_sigma is None
    with pytest.raises(ValueError, match=r"\(B, 1200\)"):
        m(torch.zeros(3, 150))
    with pytest.raises(ValueError, match="latent"):
        VAEConfig(latent=0)


def test_gaussian_nll_is_eq_4_8() -> None:
    with torch.no_grad():
        out = PoseVAE(TINY)(torch.zeros(1, TINY.in_dim), sample=False)
    y = torch.randn(1, TINY.out_dim)
    loss = vae_loss(out, y, kl_weight=0.0)
    assert out.log_sigma is not None
    s2 = torch.exp(2 * out.log_sigma)
    ref = (0.5 * math.log(2 * math.pi) + 0.5 * torch.log(s2) + (y - out.mean) ** 2 / (2 * s2)).sum()
    assert float(loss.reconstruction) == pytest.approx(float(ref), rel=1e-5)
    # Masked coordinates don't count; the KL term is added with its weight.
    mask = torch.zeros_like(y)
    assert float(vae_loss(out, y, mask, kl_weight=0.0).reconstruction) == 0.0
    assert float(vae_loss(out, y, kl_weight=2.0).total) == pytest.approx(float(ref + 2 * out.kl.sum()), rel=1e-5)


def _synthetic(n: int, cfg: VAEConfig, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Sinusoids of random phase and frequency: the future follows from the past."""
    g = np.random.default_rng(seed)
    t = np.arange(cfg.frames_in + cfg.frames_out) / 10.0
    phase = g.uniform(0, 2 * np.pi, (n, cfg.points * 3, 1))
    freq = g.uniform(0.5, 1.5, (n, cfg.points * 3, 1))
    sig = np.sin(freq * t + phase).transpose(0, 2, 1)  # (n, T, points*3)
    x = sig[:, : cfg.frames_in].reshape(n, -1)
    y = (sig[:, cfg.frames_in :] - sig[:, cfg.frames_in - 1 : cfg.frames_in]).reshape(n, -1)
    return torch.tensor(x, dtype=torch.float32), torch.tensor(y, dtype=torch.float32)


def test_a_few_training_steps_on_a_tiny_synthetic_set_lower_the_loss() -> None:
    torch.manual_seed(0)
    x, y = _synthetic(256, TINY)
    for mean_loss in ("likelihood", "point"):
        model = PoseVAE(TINY)
        opt = torch.optim.Adam(model.parameters(), lr=3e-3)
        model.eval()
        with torch.no_grad():
            before = float(vae_loss(model(x, sample=False), y, mean_loss=mean_loss).total)
        model.train()
        for _ in range(150):
            loss = vae_loss(model(x), y, kl_weight=0.1, mean_loss=mean_loss)
            opt.zero_grad()
            loss.total.backward()
            opt.step()
        model.eval()
        with torch.no_grad():
            after = vae_loss(model(x, sample=False), y, mean_loss=mean_loss)
        assert float(after.total) < before - 0.2 * abs(before), (mean_loss, before, float(after.total))
        assert float(after.mse) < float((y**2).mean()) * 0.8


def test_fit_model_early_stops_checkpoints_and_resumes(tmp_path: Path) -> None:
    torch.manual_seed(0)
    x, y = _synthetic(256, TINY)
    xv, yv = _synthetic(64, TINY, seed=1)
    train_set = vf._Set(x, y, torch.ones_like(y), np.zeros(256, int))
    val_set = vf._Set(xv, yv, torch.ones_like(yv), np.zeros(64, int))
    opts = tr.TrainOptions(batch_size=16, patience=3, kl_warmup=1, seed=3, mirror=False)
    ck = tmp_path / "tiny.ckpt.pt"
    progress = vf._Progress(io.StringIO(), enabled=False)
    model = PoseVAE(TINY)
    res = tr.fit_model("tiny", model, train_set, val_set, epochs=12, lr=3e-3, kl_weight=0.1,
                       opts=opts, checkpoint=ck, deadline=math.inf, progress=progress)
    assert ck.is_file()
    assert res["best_val_error"] < res["val_error_zero_change"]
    assert 1 <= res["epochs_run"] <= 12 and res["history"][0]["epoch"] == 1
    # Resuming continues after the last epoch (here: the run had ended, so nothing is left)
    # and ends holding the best state.
    again = PoseVAE(TINY)
    res2 = tr.fit_model("tiny", again, train_set, val_set, epochs=res["epochs_run"], lr=3e-3, kl_weight=0.1,
                        opts=tr.TrainOptions(batch_size=16, patience=3, resume=True, mirror=False),
                        checkpoint=ck, deadline=math.inf, progress=progress)
    assert res2["best_val_error"] == res["best_val_error"]
    for a, b in zip(model.state_dict().values(), again.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)


def test_weights_round_trip_and_clear_errors(tmp_path: Path) -> None:
    model = PoseVAE(VAEConfig.torso())
    path = tmp_path / "torso.pt"
    save_weights(model, path, extra={"note": "x"})
    loaded, extra = load_weights(path, expect=VAEConfig.torso())
    assert extra == {"note": "x"}
    x = torch.randn(2, 150)
    torch.testing.assert_close(loaded.predict(x)[0], model.eval().predict(x)[0], atol=1e-2, rtol=1e-2)
    # Weights of another shape: a clear error naming the difference.
    with pytest.raises(WeightsError, match=r"another model shape.*points"):
        load_weights(path, expect=VAEConfig.limbs())
    # A tampered tensor shape.
    blob = torch.load(path, weights_only=True)
    blob["state_dict"]["dec_mean.weight"] = torch.zeros(3, 3)
    bad = tmp_path / "bad.pt"
    torch.save(blob, bad)
    with pytest.raises(WeightsError, match=r"shape mismatch.*dec_mean\.weight"):
        load_weights(bad)
    del blob["state_dict"]["dec_mean.weight"]
    torch.save(blob, bad)
    with pytest.raises(WeightsError, match="missing tensors"):
        load_weights(bad)
    torch.save({"something": 1}, bad)
    with pytest.raises(WeightsError, match="not a hri_gym VAE weights file"):
        load_weights(bad)
    bad.write_bytes(b"not a torch file")
    with pytest.raises(WeightsError, match="cannot read"):
        load_weights(bad)


# ---------------------------------------------------------------------------------------------
# The predictor, with random weights
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def random_predictor() -> VAEPredictor:
    torch.manual_seed(0)
    return VAEPredictor(PoseVAE(VAEConfig.limbs()), PoseVAE(VAEConfig.torso()), num_threads=None)


def _history(n: int = 50, seed: int = 0) -> np.ndarray:
    g = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    pos = np.repeat(STANDING[None], n, axis=0).copy() + np.array([1.0, 0.5, -0.8])
    pos[:, L_HAND, 0] += 0.2 * np.sin(3 * t)
    return pos + 0.003 * g.standard_normal(pos.shape)


def test_predictor_interface_and_shapes(random_predictor: VAEPredictor) -> None:
    p = random_predictor
    assert isinstance(p, Predictor)
    assert (p.history_length, p.horizon, p.rate_hz) == (50, 50, 30.0)
    out = p.predict(_history(), made_at=2.5)
    assert isinstance(out, VAEPrediction) and isinstance(out, Prediction)
    assert out.mean.shape == (50, 9, 3) and out.sigma.shape == (50, 9, 3)
    assert out.made_at == 2.5 and not out.fallback and out.fallback_reason == ""
    assert np.isfinite(out.sigma).all() and (out.sigma >= 0).all()
    assert out.point_sigma.shape == (50, 9)


def test_batch_matches_single_predictions(random_predictor: VAEPredictor) -> None:
    hs = np.stack([_history(seed=s) for s in range(3)])
    batch = random_predictor.forecast_batch(hs)
    for i in range(3):
        one = random_predictor.predict(hs[i])
        # float32 networks: a batch and a single row may round differently
        np.testing.assert_allclose(one.mean, batch.mean[i], rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(one.sigma, batch.sigma[i], rtol=1e-5, atol=1e-7)


def test_faded_offset_closes_the_gap(random_predictor: VAEPredictor) -> None:
    h = _history()
    fc = random_predictor.forecast_batch(h[None])
    last = h[-1]
    gap = fc.raw_mean[0, 0] - last
    assert np.linalg.norm(gap, axis=-1).max() > 1e-3  # random weights leave a gap
    # Eq. 4.9-4.10: P_final[k] = P[k] - alpha * f_r^k * (P[0] - last).
    k = np.arange(50)[:, None, None]
    np.testing.assert_allclose(fc.mean[0], fc.raw_mean[0] - 0.95 * 0.95**k * gap, atol=1e-12)
    np.testing.assert_allclose(fc.mean[0, 0] - last, 0.05 * gap, atol=1e-12)
    full = VAEPredictor(random_predictor.limbs, random_predictor.torso, fade_alpha=1.0, num_threads=None)
    np.testing.assert_allclose(full.predict(h).mean[0], last, atol=1e-9)
    off = VAEPredictor(random_predictor.limbs, random_predictor.torso, fade_alpha=0.0, num_threads=None)
    np.testing.assert_allclose(off.predict(h).mean, fc.raw_mean[0], atol=1e-9)


def test_missing_joints_are_filled_and_bad_input_raises(random_predictor: VAEPredictor) -> None:
    h = _history()
    mask = np.ones((50, N_JOINTS), bool)
    mask[-3:, L_HAND] = False
    holes = h.copy()
    holes[~mask] = np.nan
    out = random_predictor.predict(holes, mask)
    assert not out.fallback and np.isfinite(out.mean).all()
    with pytest.raises(ValueError, match="NaN or infinite"):
        random_predictor.predict(holes)  # NaN marked valid
    with pytest.raises(ValueError, match=r"shape \(50, 9, 3\)"):
        random_predictor.predict(h[:40])
    never = mask.copy()
    never[:, L_HAND] = False
    with pytest.raises(ValueError, match="never valid"):
        random_predictor.predict(h, never)
    with pytest.raises(ValueError, match="made_at"):
        random_predictor.predict(h, made_at=float("nan"))


def test_fallback_to_zero_velocity_with_a_flag(random_predictor: VAEPredictor) -> None:
    h = _history()
    # The left forearm is never seen whole: its length can't be estimated yet.
    mask = np.ones((50, N_JOINTS), bool)
    mask[:, L_ELBOW] = np.arange(50) % 2 == 0
    mask[:, L_HAND] = ~mask[:, L_ELBOW]
    out = random_predictor.predict(h, mask)
    assert out.fallback and "limb lengths" in out.fallback_reason
    filled_last = h[-1].copy()
    filled_last[L_ELBOW] = h[-2, L_ELBOW]
    np.testing.assert_allclose(out.mean, np.broadcast_to(filled_last, (50, 9, 3)))
    # A joint unobserved for longer than max_stale_frames.
    mask = np.ones((50, N_JOINTS), bool)
    mask[-20:, L_HAND] = False
    out = random_predictor.predict(h, mask)
    assert out.fallback and "left_hand" in out.fallback_reason
    # With a calibration the fallback has its own sigma, growing with the staleness.
    cal = SigmaCalibration(np.ones((50, 9)), np.zeros((50, 3, 3)), np.linspace(0.01, 0.2, 50)[:, None].repeat(9, 1))
    p = VAEPredictor(random_predictor.limbs, random_predictor.torso, cal, num_threads=None)
    out = p.predict(h, mask)
    assert out.fallback
    assert out.sigma[0, L_HAND, 0] > out.sigma[0, 0, 0] > 0


def test_calibration_values_are_checked() -> None:
    with pytest.raises(ValueError, match="shapes"):
        SigmaCalibration(np.ones((50, 9)), np.zeros((40, 3, 3)), np.zeros((50, 9)))
    with pytest.raises(ValueError, match=">= 0"):
        SigmaCalibration(-np.ones((50, 9)), np.zeros((50, 3, 3)), np.zeros((50, 9)))
    cal = SigmaCalibration.uncalibrated(50)
    back = SigmaCalibration.from_dict(cal.to_dict())
    np.testing.assert_array_equal(back.scale, cal.scale)
    np.testing.assert_array_equal(back.torso_log_var, cal.torso_log_var)


def test_the_torso_sigma_grows_with_the_torso_motion(random_predictor: VAEPredictor) -> None:
    from hri_gym.humans.prediction.vae_predictor import torso_motion

    log_var = np.zeros((50, 3, 3))
    log_var[..., 0] = np.log(1e-4)  # 1 cm at rest ...
    log_var[..., 1] = 1.0  # ... growing with the speed
    cal = SigmaCalibration(np.ones((50, 9)), log_var, np.zeros((50, 9)))
    p = VAEPredictor(random_predictor.limbs, random_predictor.torso, cal, num_threads=None)
    still = np.repeat(STANDING[None], 50, axis=0)
    walking = still + (np.arange(50) / 30.0)[:, None, None] * np.array([0.8, 0.0, 0.0])
    f = torso_motion(np.stack([still, walking]))
    assert f[0, 1] < f[1, 1] and f[0, 2] < f[1, 2]
    s_still = p.predict(still).sigma[:, 0]
    s_walk = p.predict(walking).sigma[:, 0]
    assert (s_walk > 2 * s_still).all()


def test_calibration_version_2_round_trips_and_version_1_still_loads() -> None:
    rng = np.random.default_rng(0)
    slope = rng.uniform(0.0, 1.0, (50, N_JOINTS))
    cal = SigmaCalibration(np.ones((50, 9)), np.zeros((50, 3, 3)), np.zeros((50, 9)), speed_slope=slope)
    data = cal.to_dict()
    assert data["version"] == 2
    back = SigmaCalibration.from_dict(data)
    np.testing.assert_allclose(back.speed_slope, slope, atol=1e-5)
    # A record written before the speed-dependent scale (no version, slope or torso weight).
    old = {k: data[k] for k in ("scale", "torso_log_var", "zero_velocity_sigma")}
    v1 = SigmaCalibration.from_dict(old)
    assert not v1.speed_slope.any() and (v1.torso_scale == 1).all()
    np.testing.assert_array_equal(v1.joint_scale(np.zeros((2, 9)) + 3.0), np.ones((2, 50, 9)))
    with pytest.raises(WeightsError, match="version"):
        SigmaCalibration.from_dict({**data, "version": 3})
    with pytest.raises(WeightsError, match="shapes"):
        SigmaCalibration.from_dict({**data, "speed_slope": np.zeros((50, 8)).tolist()})


def test_the_limb_sigma_grows_with_the_joint_speed(random_predictor: VAEPredictor) -> None:
    from hri_gym.humans.prediction.vae_predictor import JOINT_SPEED_REF, joint_speed

    still = np.repeat(STANDING[None], 50, axis=0)
    waving = still.copy()
    waving[:, L_HAND, 2] += 0.15 * np.sin(np.arange(50) / 30.0 * 2 * math.pi)
    f = joint_speed(np.stack([still, waving]))
    assert f[1, L_HAND] > f[0, L_HAND] and f[1, 0] == f[0, 0]
    at_ref = still.copy()
    at_ref[:, L_HAND, 0] += np.arange(50) * JOINT_SPEED_REF / 30.0
    assert abs(joint_speed(at_ref[None])[0, L_HAND]) < 1e-9  # the scale is `scale` at the reference
    slope = np.full((50, 9), 0.5)
    base = SigmaCalibration(np.ones((50, 9)), np.zeros((50, 3, 3)), np.zeros((50, 9)))
    cal = SigmaCalibration(np.ones((50, 9)), np.zeros((50, 3, 3)), np.zeros((50, 9)), speed_slope=slope)
    p0 = VAEPredictor(random_predictor.limbs, random_predictor.torso, base, num_threads=None)
    p1 = VAEPredictor(random_predictor.limbs, random_predictor.torso, cal, num_threads=None)
    ratio = p1.predict(waving).sigma / p0.predict(waving).sigma
    np.testing.assert_allclose(ratio[:, L_HAND], np.exp(0.5 * f[1, L_HAND]))
    np.testing.assert_allclose(ratio[:, 0], np.exp(0.5 * f[1, 0]))


def test_speed_calibration_covers_each_group_and_speed_on_a_synthetic_set() -> None:
    from hri_gym.humans.prediction import evaluate as ev

    # Squared Mahalanobis distances of unit-sigma Gaussians, whose true sigma grows with the
    # speed feature (log slope 0.4) and is 1.3 times larger in the second group, which is also
    # slower: a pooled regression would find the slope too small, a pooled scale too small for it.
    rng = np.random.default_rng(1)
    n, h = 6000, 4
    group = np.where(np.arange(n) < n // 2, "calm", "lively")
    x = rng.uniform(-2.0, 1.0, (n, N_JOINTS)) - (group == "lively")[:, None] * 0.8
    true_log_sigma = 0.4 * x + np.log(1.3) * (group == "lively")[:, None]
    z = rng.standard_normal((n, h, N_JOINTS, 3))
    m2 = (z**2).sum(-1) * np.exp(2 * true_log_sigma)[:, None]
    observed = rng.uniform(size=(n, h, N_JOINTS)) > 0.05
    y = np.log(m2)
    slope = ev._fit_speed_slope(y, observed, x, group)
    np.testing.assert_allclose(slope / 2, 0.4, atol=0.08)
    scale = ev._worst_group_scale(y - slope[None] * x[:, None], observed, group)
    s = scale[None] * np.exp(slope[None] / 2 * x[:, None])
    inside = m2 / s**2 <= ev._CHI2_3_95
    # The worst group is covered at 95 %; the other, whose sigma is 1.3 times smaller, more.
    for g, lo, hi in (("calm", 0.97, 0.999), ("lively", 0.93, 0.97)):
        sel = group == g
        cov = (inside[sel] & observed[sel]).sum() / observed[sel].sum()
        assert lo <= cov <= hi, (g, cov)
        # ... and in the slow and fast thirds of the worst group alike
        if g == "lively":
            for part in (x[sel] < np.quantile(x[sel], 1 / 3), x[sel] > np.quantile(x[sel], 2 / 3)):
                o = observed[sel] & part[:, None]
                assert 0.92 <= (inside[sel] & o).sum() / o.sum() <= 0.98
