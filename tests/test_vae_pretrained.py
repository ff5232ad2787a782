"""The shipped VAE weights, the training and evaluation commands, and the filter with the VAE."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from people import STANDING

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

import gymnasium as gym  # noqa: E402

import hri_gym  # noqa: E402
from hri_gym.humans.prediction import VAEPredictor  # noqa: E402
from hri_gym.humans.prediction import evaluate as ev  # noqa: E402
from hri_gym.humans.prediction import train as tr  # noqa: E402
from hri_gym.humans.prediction.vae import WeightsError, save_weights  # noqa: E402
from hri_gym.humans.skeleton import N_JOINTS  # noqa: E402
from hri_gym.safety import SafetyFilter  # noqa: E402

DATA = os.environ.get("HRI_GYM_DATA")
needs_data = pytest.mark.skipif(
    not (DATA and (Path(DATA) / "buetepage_data4").is_dir()),
    reason="needs the recorded data (HRI_GYM_DATA with buetepage_data4/)",
)


@pytest.fixture(scope="module")
def pretrained() -> VAEPredictor:
    return VAEPredictor.pretrained()


def test_shipped_weights_load_with_their_record(pretrained: VAEPredictor) -> None:
    rec = pretrained.record
    assert rec["format"] == "hri_gym.vae_record/1"
    assert rec["split"]["test"] and rec["split"]["val"] and rec["split"]["train"]
    assert not set(rec["split"]["test"]) & set(rec["split"]["train"])
    assert not set(rec["split"]["val"]) & set(rec["split"]["train"])
    assert pretrained.calibration.scale.shape == (50, N_JOINTS)
    # The shipped calibration is version 2: the limb scale grows with the joint's speed.
    assert rec["calibration"]["version"] == 2
    assert pretrained.calibration.speed_slope.shape == (50, N_JOINTS)
    assert (pretrained.calibration.speed_slope >= 0).all() and pretrained.calibration.speed_slope.any()
    assert (pretrained.limbs.config.in_dim, pretrained.torso.config.in_dim) == (1200, 150)
    folder = Path(hri_gym.__file__).parent / "data" / "vae"
    size = sum(f.stat().st_size for f in folder.iterdir() if f.is_file())
    assert size < 25e6


def test_a_static_person_is_predicted_static(pretrained: VAEPredictor) -> None:
    body = STANDING + np.array([1.2, 0.3, -0.8])
    rng = np.random.default_rng(0)
    for noise in (0.0, 0.002):
        history = body[None] + noise * rng.standard_normal((50, N_JOINTS, 3))
        out = pretrained.predict(history, made_at=3.0)
        assert not out.fallback
        drift = np.linalg.norm(out.mean - history[-1], axis=-1)
        assert drift.max() < 0.03, drift.max()  # every joint stays within 3 cm over 1.67 s
        assert np.isfinite(out.sigma).all() and (out.point_sigma > 0).all()


def test_the_filter_runs_with_the_vae_predictor(pretrained: VAEPredictor) -> None:
    env = SafetyFilter(gym.make("hri_gym/StaticTarget-v0"), predictor=pretrained, k_sigma=0.2)
    env.reset(seed=0)
    for _ in range(5):
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
        report = info["safety_filter"]
        assert "predictor_failed" not in " ".join(report["reasons"]), report
        if terminated or truncated:
            break
    env.close()


def test_loading_mismatched_weights_is_a_clear_error(tmp_path: Path, pretrained: VAEPredictor) -> None:
    save_weights(pretrained.torso, tmp_path / "limbs.pt")  # the torso model where the limbs go
    save_weights(pretrained.torso, tmp_path / "torso.pt")
    (tmp_path / "vae_record.json").write_text(json.dumps({}))
    with pytest.raises(WeightsError, match=r"limb weights.*another model shape"):
        VAEPredictor.from_dir(tmp_path)
    with pytest.raises(FileNotFoundError, match=r"limbs\.pt"):
        VAEPredictor.from_dir(tmp_path / "nothing")


def test_train_with_nothing_to_train_on(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "buetepage_data4").mkdir()
    assert tr.main(["--data", str(tmp_path), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    assert "no clips" in capsys.readouterr().err
    short = tmp_path / "buetepage_data4" / "waving" / "pair_0_rec_0_user_1.txt"
    short.parent.mkdir()
    frame = " ".join(["0.033", "8"] + ["100.0"] * 24)
    short.write_text("\n".join([frame] * 20))
    (tmp_path / "buetepage_data4" / "waving" / "pair_4_rec_0_user_1.txt").write_text("\n".join([frame] * 20))
    assert tr.main(["--data", str(tmp_path), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    assert "nothing to train on" in capsys.readouterr().err


def _write_buetepage(path: Path, frames: np.ndarray) -> None:
    """``frames`` ``(T, 8, 3)`` metres in the sensor's joint order and axes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [" ".join(["0.0333", "8", *(f"{v:.2f}" for v in (1000 * f).ravel())]) for f in frames]
    path.write_text("\n".join(lines))


def _sensor_person(n: int, seed: int) -> np.ndarray:
    """A person waving, in the Bütepage sensor frame (x sideways, y up, z depth), ``(n, 8, 3)``."""
    rng = np.random.default_rng(seed)
    # torso, head, right shoulder, left shoulder, right elbow, left elbow, right hand, left hand
    base = np.array([[0, 1.2, 2], [0, 1.6, 2], [0.16, 1.4, 2], [-0.16, 1.4, 2], [0.18, 1.15, 2],
                     [-0.18, 1.15, 2], [0.2, 0.9, 2], [-0.2, 0.9, 2]], dtype=float)
    t = np.arange(n) / 30.0
    out = np.repeat(base[None], n, axis=0)
    out[:, 6, 1] += 0.25 * (1 + np.sin(2.5 * t + seed))
    out[:, 4, 1] += 0.1 * (1 + np.sin(2.5 * t + seed))
    return out + 0.002 * rng.standard_normal(out.shape)


@pytest.mark.slow
def test_train_and_evaluate_commands_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "data"
    for pair in (0, 2, 4, 1):
        for user in (1, 2):
            _write_buetepage(root / "buetepage_data4" / "waving" / f"pair_{pair}_rec_0_user_{user}.txt",
                             _sensor_person(180, 10 * pair + user))
    out = tmp_path / "weights"
    rc = tr.main(["--data", str(root), "--datasets", "buetepage", "--out", str(out), "--epochs", "2",
                  "--torso-epochs", "2", "--no-progress", "--val-stride", "5", "--stride", "3"])
    assert rc == 0
    rec = json.loads((out / "vae_record.json").read_text())
    assert all("pair_1_" in n for n in rec["split"]["test"]) and len(rec["split"]["test"]) == 2
    assert all("pair_4_" in n for n in rec["split"]["val"])
    assert rec["models"]["limbs"]["epochs_run"] == 2 and "calibration" in rec
    assert (out / "checkpoints" / "limbs.ckpt.pt").is_file()
    capsys.readouterr()
    assert ev.main(["--weights", str(out), "--data", str(root), "--stride", "10"]) == 0
    text = capsys.readouterr().out
    for piece in ("zero velocity", "constant velocity", "faded offset", "95 % region", "log sigma"):
        assert piece in text


@needs_data
@pytest.mark.slow
def test_pretrained_on_the_held_out_recordings(pretrained: VAEPredictor) -> None:
    from hri_gym.humans.prediction.motion_data import load_split, make_windows

    split = pretrained.record["split"]
    recs = load_split(DATA, test=tuple(split["test_patterns"]), val=tuple(split["val_patterns"]))["test"]
    windows = make_windows([r for r in recs if r.name.startswith("buetepage")], stride=5)
    _, groups = ev.evaluate_windows(pretrained, windows)
    s = groups["buetepage"]
    assert s["first_frame_gap_mm"]["vae_faded"] < 5.0
    assert 0.85 <= s["coverage_95"] <= 0.99
