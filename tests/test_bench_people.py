"""Issue 13: speed-aware safety metrics, the calibrated perception model, the people axis, the
borrowed-sigma controls, forecast scoring and the faults experiment."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from benchmarks import suite
from benchmarks.calibrate_perception import jitter
from benchmarks.episode_metrics import MOVING_SPEED, Trajectory, compute, forecast_metrics
from benchmarks.spec import ExperimentError, episode_specs, load_experiment, resolve
from hri_gym.humans import ArrayHuman, PerceivedHuman
from hri_gym.humans.perception import PerceptionModel, calibrated, calibration
from hri_gym.humans.prediction import ConstantVelocityPredictor, ZeroVelocityPredictor
from hri_gym.humans.prediction.borrowed import BorrowedSigmaPredictor
from hri_gym.metrics import SafetyMetrics
from tests.people import STANDING, walking_person

# -- speed-aware metrics on hand-made trajectories ---------------------------------------------


def _traj(head: list[float], speed: list[float], closing: list[float], contact: list[bool],
          contact_speed: list[float], dt: float = 0.1) -> Trajectory:
    """One entity; only the head region active (1.0 m)."""
    n = len(head)
    dist = np.full((n, 1, 3), 5.0)
    dist[:, 0, 2] = head
    close = np.zeros((n, 1, 3))
    close[:, 0, 2] = closing
    return Trajectory(
        time=np.arange(n) * dt, distance=dist, d_safe={"arms": 0.0, "torso": 0.0, "head": 1.0},
        collision=np.array(contact), entity_speed=np.array(speed)[:, None], closing_speed=close,
        contact_speed=np.array(contact_speed),
    )


def test_person_walking_into_a_stopped_robot_counts_inside_but_not_moving() -> None:
    # The robot stands still; the person walks in (distance falls), touches it for 3 steps.
    head = [1.5, 1.2, 0.9, 0.6, 0.3, 0.0, 0.0, 0.0]
    n = len(head)
    m = compute(_traj(head, [0.0] * n, [0.0] * n, [False] * 5 + [True] * 3, [0.0] * n))
    assert m["time_inside_any"] == pytest.approx(0.6)
    assert m["collision_steps"] == 3
    assert m["moving_contact_steps"] == 0
    assert m["time_inside_moving_any"] == 0.0
    assert m["closing_speed_max_inside"] == 0.0


def test_robot_driving_into_a_person_counts_moving_time_contacts_and_closing_speed() -> None:
    head = [1.5, 1.2, 0.9, 0.6, 0.3, 0.0, 0.0]
    speed = [0.0, 0.3, 0.3, 0.3, 0.3, 0.3, 0.02]  # last step: slower than MOVING_SPEED
    closing = [0.0, 0.3, 0.3, 0.25, 0.2, 0.1, 0.0]
    contact = [False] * 5 + [True, True]
    m = compute(_traj(head, speed, closing, contact, [0, 0, 0, 0, 0, 0.3, 0.02]))
    assert m["time_inside_any"] == pytest.approx(0.5)  # samples 2-6
    assert m["time_inside_moving_any"] == pytest.approx(0.4)  # samples 2-5
    assert m["moving_contact_steps"] == 1
    assert m["closing_speed_max_inside"] == pytest.approx(0.3)  # sample 2, inside at 0.9 m


def test_closing_speed_counts_only_inside_and_never_negative() -> None:
    head = [0.8, 0.9, 1.2, 1.1]
    m = compute(_traj(head, [0.2] * 4, [-0.2, -0.1, 0.9, 0.5], [False] * 4, [0.0] * 4))
    assert m["closing_speed_max_inside"] == 0.0  # receding while inside; fast only outside
    assert MOVING_SPEED == 0.05


def test_speed_metrics_follow_the_closest_entity() -> None:
    # Two entities: the still one is inside, the moving one far away: not "moving inside".
    n = 4
    dist = np.full((n, 2, 3), 5.0)
    dist[:, 0, 2] = 0.5
    dist[:, 1, 2] = 3.0
    speed = np.array([[0.0, 1.0]] * n)
    m = compute(Trajectory(time=np.arange(n) * 0.1, distance=dist, entities=("ee", "joint6"),
                           d_safe={"head": 1.0}, entity_speed=speed, closing_speed=np.zeros((n, 2, 3))))
    assert m["time_inside_any"] == pytest.approx(0.4)
    assert m["time_inside_moving_any"] == 0.0


def test_speed_metrics_are_nan_without_speeds_and_shapes_are_checked() -> None:
    m = compute(Trajectory(time=[0.0, 0.1], distance=np.full((2, 3), 0.5), d_safe={"head": 1.0}))
    assert np.isnan(m["time_inside_moving_any"]) and np.isnan(m["moving_contact_steps"])
    with pytest.raises(ValueError, match="entity_speed must have shape"):
        Trajectory(time=[0.0, 0.1], distance=np.full((2, 3), 0.5), d_safe={}, entity_speed=np.zeros(2))


def test_safety_metrics_give_robot_caused_closing_speed() -> None:
    m = SafetyMetrics(("ee",), {"arms": 0.4, "torso": 0.5, "head": 0.6})
    person = STANDING + np.array([1.0, 0.0, 0.0])
    point = np.array([[0.3, 0.0, 1.62]])
    first = m.update(point, person, False, time=0.0)
    assert first["entity_speed"]["ee"] == 0.0
    # The person steps 5 cm towards a still robot: no robot speed, no robot closing speed.
    still = m.update(point, person - np.array([0.05, 0.0, 0.0]), False, time=0.1)
    assert still["entity_speed"]["ee"] == 0.0
    assert still["robot_closing_speed"]["ee"]["head"] == pytest.approx(0.0, abs=1e-9)
    # The robot moves 2 cm straight at the head: 0.2 m/s, all of it closing.
    moved = m.update(point + np.array([[0.02, 0.0, 0.0]]), person - np.array([0.05, 0.0, 0.0]), False, time=0.2)
    assert moved["entity_speed"]["ee"] == pytest.approx(0.2)
    assert moved["robot_closing_speed"]["ee"]["head"] == pytest.approx(0.2, rel=1e-6)


# -- the calibrated perception model ------------------------------------------------------------


def test_jitter_estimator_returns_the_std_of_white_noise_on_smooth_motion() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(3000) / 60.0
    smooth = np.stack([np.sin(t), 0.5 * t, np.cos(0.7 * t)], axis=1)
    r = jitter(smooth + rng.normal(0.0, 0.01, smooth.shape))
    assert np.sqrt(np.mean(r**2)) == pytest.approx(0.01, rel=0.05)


def test_calibration_file_holds_a_measured_model() -> None:
    cal = calibration()
    model = calibrated()
    assert 0.0 < model.noise_std < 0.2  # metres: a detector's jitter, not a unit slip
    assert model.depth_rms_1m == pytest.approx(0.08 / (390.4 * 0.050), rel=1e-3)
    assert model.offset_std(2.0)[0] == pytest.approx(4 * model.depth_rms_1m)
    assert 0.0 < model.latency < 0.5
    assert cal["measured"]["frames"] >= 200


def _observe_stream(model: PerceptionModel, poses: np.ndarray, seed: int = 3) -> tuple[np.ndarray, np.ndarray, list]:
    seen = PerceivedHuman(ArrayHuman(poses), model)
    seen.reset(seed)
    frames = [seen.observe(k / 30.0) for k in range(len(poses))]
    pos = np.array([f.positions for f in frames])
    valid = np.array([f.valid for f in frames])
    return pos, valid, frames


def test_noise_model_reproduces_its_measured_statistics() -> None:
    cal = calibration()
    # Landmark jitter and lost joints alone (depth and pixel terms off), on a walking person:
    # the calibration's own estimator finds the calibrated noise again.
    model = calibrated(depth_rms_1m=0.0, anchor_std=0.0, latency=0.0)
    poses = walking_person(2.5, 1.0, 60.0)
    pos, valid, _ = _observe_stream(model, poses)
    full = valid.all(axis=1)
    assert 1.0 - valid.mean() == pytest.approx(cal["joint_loss_rate"], abs=0.01)
    r = jitter(np.where(valid[..., None], pos, poses)[full])
    assert np.sqrt(np.mean(r**2)) == pytest.approx(cal["noise_std"], rel=0.08)
    # Dropped frames: the share of repeated frames is the drop rate.
    dropped = calibrated(drop_rate=0.3, latency=0.0)
    _, _, frames = _observe_stream(dropped, poses[:1800])
    repeats = np.mean([a.time == b.time for a, b in zip(frames[1:], frames[:-1], strict=True)])
    assert repeats == pytest.approx(0.3, abs=0.03)


def test_depth_noise_grows_with_distance_squared_along_the_ray() -> None:
    model = PerceptionModel(depth_rms_1m=0.004, camera_position=(0.0, 0.0, 1.15))
    for z in (1.0, 3.0):
        poses = np.repeat((STANDING + np.array([z, 0.0, 0.0]))[None], 3000, axis=0)
        pos, _, _ = _observe_stream(model, poses)
        torso_x = pos[:, 0, 0] - z  # the camera looks along +x at torso height
        assert np.std(torso_x) == pytest.approx(0.004 * z**2, rel=0.08)
        assert np.std(pos[:, 0, 1]) < 1e-9  # no lateral term without anchor_std


def test_latency_delivers_the_frame_captured_that_long_ago() -> None:
    seen = PerceivedHuman(ArrayHuman(walking_person(2.0, 1.0, 2.0)), PerceptionModel(latency=0.133))
    seen.reset(0)
    frame = seen.observe(1.0)
    assert frame.time == pytest.approx(26 / 30)  # floor((1.0 - 0.133) * 30) = 26
    with pytest.raises(ValueError, match="latency"):
        PerceptionModel(latency=-0.1)


# -- prediction controls and forecast scores ----------------------------------------------------


def test_borrowed_sigma_keeps_the_point_forecast_and_takes_the_sigma() -> None:
    hist = walking_person(2.0, 1.6, 49 / 30)
    assert hist.shape[0] == 50
    source = ZeroVelocityPredictor(sigma_rate=0.3)
    both = BorrowedSigmaPredictor(ConstantVelocityPredictor(), source)
    p = both.predict(hist, made_at=1.0)
    np.testing.assert_allclose(p.mean, ConstantVelocityPredictor().predict(hist).mean)
    np.testing.assert_allclose(p.sigma, source.predict(hist).sigma)
    assert p.made_at == 1.0
    with pytest.raises(ValueError, match="horizon"):
        BorrowedSigmaPredictor(ZeroVelocityPredictor(horizon=10), source)


def test_forecast_scores_are_zero_for_a_perfect_forecast_and_grow_for_holding_still() -> None:
    poses = walking_person(2.0, 1.0, 4.0)  # 0.25 m/s
    human = ArrayHuman(poses)
    h = 30
    perfect = (0.0, poses[1 : h + 1], np.zeros((h, 9)))
    held = (0.0, np.repeat(poses[:1], h, axis=0), np.full((h, 9), 0.1))
    scored = suite.score_forecasts([perfect, held], human, 30.0, end=4.0)
    assert scored["error"].shape == (2, h)
    np.testing.assert_allclose(scored["error"][0], 0.0, atol=1e-9)
    np.testing.assert_allclose(scored["error"][1], 0.25 * np.arange(1, h + 1) / 30.0, atol=1e-9)
    m = forecast_metrics(scored["error"][1:], scored["inside"][1:], 30.0)
    assert m["forecast_err_1s"] == pytest.approx(0.25)
    assert m["forecast_coverage"] == pytest.approx(np.mean(0.25 * np.arange(1, h + 1) / 30 <= 0.2))
    # A forecast whose horizon passes the episode's end is not scored.
    assert suite.score_forecasts([perfect], human, 30.0, end=0.5)["error"].shape == (0, h)


# -- the people axis and the experiments -------------------------------------------------------

TINY = """
title = "tiny people"
env = "hri_gym/StaticTarget-v0"
policy = "go_to_target"
duration = 1.0
headline = ["time_inside_any"]

[scenario]
name = "approach_stay_leave"
params = { start_distance = 1.4, stay_distance = 0.8, wait = 0.0, stay = 0.5, away = 0.2 }

[recorded]
clips = ["buetepage/waving/pair_1_rec_0_user_1", "thumm/ObjectInspection/7"]
position = [1.2, 0.0]

[filter]
d_safe = { arms = 0.0, torso = 0.0, head = 1.0 }

[[axis]]
name = "people"
levels = [
  { label = "scripted", people = "scripted" },
  { label = "recorded", people = "recorded" },
  { label = "perceived", people = "perceived", perception = { noise = 2.0, latency = 0.066 } },
]
"""


def _tiny(tmp_path: Path, text: str = TINY) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


def test_people_axis_expands_to_recorded_clips_and_perception(tmp_path: Path) -> None:
    exp = load_experiment(_tiny(tmp_path))
    specs = {(s["condition"], s["seed"]): s for s in episode_specs(exp, [0, 1], quick=False, series_seed=0)}
    assert specs[("recorded", 0)]["scenario"] == "buetepage/waving/pair_1_rec_0_user_1"
    assert specs[("recorded", 1)]["scenario"] == "thumm/ObjectInspection/7"
    assert specs[("recorded", 1)]["scenario_params"] == {"position": [1.2, 0.0]}
    perception = dict(specs[("perceived", 0)]["perception"])
    assert len(perception.pop("calibration")) == 12  # the calibration file's digest
    assert perception == {"noise": 2.0, "latency": 0.066}
    assert specs[("scripted", 0)]["perception"] is None
    assert {s["people"] for s in specs.values()} == {"scripted", "recorded", "perceived"}
    model = suite.perception_model(specs[("perceived", 0)]["perception"])
    assert model.latency == 0.066 and model.noise_std == pytest.approx(2 * calibrated().noise_std)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("[recorded]\nclips", "[recorded]\nclipz"), "unknown field 'clipz'"),
        (('people = "recorded" }', 'people = "filmed" }'), "people must be one of"),
        (("noise = 2.0,", "blur = 2.0,"), "unknown field 'blur'"),
        (('{ label = "perceived", people = "perceived",', '{ label = "perceived", people = "scripted",'),
         "sets perception but people is not 'perceived'"),
    ],
)
def test_bad_people_settings_are_clear_errors(tmp_path: Path, change: tuple[str, str], message: str) -> None:
    with pytest.raises(ExperimentError, match=message):
        load_experiment(_tiny(tmp_path, TINY.replace(*change)))


def test_recorded_people_without_a_recorded_table_is_an_error(tmp_path: Path) -> None:
    text = TINY.replace('[recorded]\nclips = ["buetepage/waving/pair_1_rec_0_user_1", "thumm/ObjectInspection/7"]\nposition = [1.2, 0.0]\n', "")
    with pytest.raises(ExperimentError, match="no \\[recorded\\] table"):
        load_experiment(_tiny(tmp_path, text))


def test_without_data_or_vae_the_rows_are_skipped_with_notes(tmp_path: Path, monkeypatch, capsys) -> None:
    text = TINY.replace(
        '[[axis]]\nname = "people"',
        '[[axis]]\nname = "m"\nlevels = [{ label = "none", predictor = "none" }, '
        '{ label = "zv_sigma", predictor = "zero_vel_sigma", k_sigma = 0.2 }]\n\n[[axis]]\nname = "people"',
    )
    out = tmp_path / "out"
    monkeypatch.setenv("HRI_GYM_DATA", str(tmp_path / "no-data"))
    monkeypatch.setattr(suite, "vae_available", lambda: (False, "no weights here"))
    assert suite.main([str(_tiny(tmp_path, text)), "--seeds", "2", "--out", str(out), "--workers", "1", "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert "recorded clip(s) are not in the data folder" in err
    assert "the VAE predictor is not available (no weights here)" in err
    summary = (out / "summary.md").read_text()
    assert "rows of 2 recorded clip(s) skipped: no data" in summary
    assert "VAE rows skipped: no weights here" in summary
    with (out / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert sorted({r["condition"] for r in rows}) == ["none/perceived", "none/scripted"]
    assert {r["status"] for r in rows} == {"ok"}
    for col in ("time_inside_moving_any", "moving_contact_steps", "closing_speed_max_inside"):
        assert all(r[col] != "" for r in rows)
    assert {r["people"] for r in rows} == {"scripted", "perceived"}


def test_shipped_experiments_have_the_people_axis_and_the_controls() -> None:
    for name in ("prediction", "jacobians", "entities", "pick-place", "baselines"):
        exp = resolve(name)
        people = {c.settings["people"] for c in exp.conditions}
        specs = episode_specs(exp, [0], quick=True, series_seed=None)
        assert people == {"scripted", "recorded", "perceived"}, name
        assert {s["people"] for s in specs} == people, name
    predictors = {c.settings["predictor"] for c in resolve("prediction").conditions}
    assert {"zero_vel_sigma", "const_vel_sigma", "vae", "zero_velocity"} <= predictors
    faults = resolve("faults")
    assert len(faults.conditions) >= 8
    assert {c.settings["people"] for c in faults.conditions} == {"perceived"}
    methods = {(c.settings["method"], c.settings["predictor"]) for c in faults.conditions}
    assert methods == {("vfi", "vae"), ("vfi", "constant_velocity"), ("potential_field", "none"),
                       ("separation_monitoring", "none"), ("none", "none")}


def test_full_run_estimate_uses_each_cost_class_ratio(tmp_path: Path) -> None:
    import json

    from benchmarks.estimate import cost_class, estimate

    (tmp_path / "episodes").mkdir()
    cheap = {"method": "vfi", "predictor": "none", "policy": "go_to_target", "people": "scripted", "duration": 10.0}
    costly = {**cheap, "predictor": "vae"}
    for i, (spec, wall) in enumerate(((cheap, 5.0), (costly, 20.0))):
        (tmp_path / "episodes" / f"e{i}.json").write_text(json.dumps({"status": "ok", "spec": spec, "wall_s": wall}))
    assert cost_class(costly) != cost_class(cheap)
    [row] = estimate(tmp_path, ["jacobians"], workers=2, scale=1.0)
    exp = resolve("jacobians")
    specs = episode_specs(exp, list(range(exp.seeds)), quick=False, series_seed=0)
    # VAE rows cost 2.0 worker-s per simulated s, constant velocity 0.5 (the cheap class);
    # perceived people are a class not seen: the overall median, 1.25.

    def ratio(s: dict) -> float:
        if s["people"] == "perceived":
            return 1.25
        return 2.0 if s["predictor"] == "vae" else 0.5

    want = sum(s["duration"] * ratio(s) for s in specs)
    assert row["worker_s"] == pytest.approx(want)
    assert row["wall_s"] == pytest.approx(want / 2)


def test_stop_reasons_are_summed_per_condition() -> None:
    from benchmarks.report import stop_reasons_by_condition

    rows = [
        {"condition": "a", "stop_reasons": "human_stale:3;camera_covered:2"},
        {"condition": "a", "stop_reasons": "human_stale:4"},
        {"condition": "b", "stop_reasons": ""},
    ]
    assert stop_reasons_by_condition(rows) == {"a": "camera_covered:2; human_stale:7"}
