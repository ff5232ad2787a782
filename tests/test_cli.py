"""The `hri-gym` command: the main job's outputs, listings and error messages."""

import csv

import numpy as np
import pytest

from hri_gym.cli import main


@pytest.mark.usefixtures("offscreen_rendering")
def test_run_writes_plot_csv_and_video(tmp_path, capsys):
    code = main(["run", "--seconds", "1.0", "--out", str(tmp_path), "--video-fps", "10"])
    assert code == 0
    out = capsys.readouterr().out
    folder = tmp_path / "static_approach_stay_leave_seed0"
    for name in ("distances.csv", "distances.png", "episode.mp4"):
        path = folder / name
        assert path.is_file() and path.stat().st_size > 0
        assert str(path) in out
    with (folder / "distances.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 51  # reset + 50 steps of 20 ms
    t = np.array([float(r["time"]) for r in rows])
    np.testing.assert_allclose(np.diff(t), 0.02, atol=1e-9)
    assert all(float(r["distance_head"]) > 0 for r in rows)
    import imageio.v2 as imageio

    frames = imageio.mimread(str(folder / "episode.mp4"), memtest=False)
    assert len(frames) == 11 and frames[0].shape == (360, 480, 3)


def test_run_pick_place_without_video(tmp_path, capsys):
    assert main(["run", "--env", "pick_place", "--human", "out_of_reach", "--seconds", "0.5",
                 "--no-video", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "picks 0, places 0" in out
    assert not (tmp_path / "pick_place_out_of_reach_seed0" / "episode.mp4").exists()


def test_unknown_scenario_is_a_clear_error(tmp_path, capsys):
    assert main(["run", "--human", "aproach_stay_leave", "--out", str(tmp_path), "--no-video"]) == 2
    err = capsys.readouterr().err
    assert "approach_stay_leave" in err  # the suggestion


def test_scenarios_are_listed(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in ("approach_stay_leave", "arm_body_head", "beside_path", "at_place_then_leave", "out_of_reach"):
        assert name in out


def test_data_list_reports_a_missing_folder(tmp_path, capsys):
    assert main(["data", "list", "--root", str(tmp_path / "nowhere")]) == 2
    assert "HRI_GYM_DATA" in capsys.readouterr().err


def test_data_list_and_a_recorded_episode(tmp_path, capsys, recorded_clips):
    if "buetepage/waving/pair_1_rec_0_user_1" not in recorded_clips or not any(c.startswith("thumm/") for c in recorded_clips):
        pytest.skip("needs both recorded data sets")
    assert main(["data", "list"]) == 0
    clips = capsys.readouterr().out.split()
    assert any(c.startswith("buetepage/") for c in clips) and any(c.startswith("thumm/") for c in clips)
    assert main(["run", "--human", "buetepage/waving/pair_1_rec_0_user_1", "--seconds", "0.5",
                 "--no-video", "--out", str(tmp_path)]) == 0


def test_options_without_a_command_run_the_main_job(tmp_path, capsys):
    assert main(["--seconds", "0.2", "--no-video", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "static_approach_stay_leave_seed0" / "distances.csv").is_file()


def test_predictor_names_are_the_registry_s_and_the_old_ones_still_work(capsys):
    from hri_gym.cli import _parser
    from hri_gym.humans.prediction.registry import PREDICTORS

    for name in PREDICTORS:
        assert _parser().parse_args(["run", "--predictor", name]).predictor == name
    args = _parser().parse_args(["run", "--predictor", "zero"])
    assert args.predictor == "zero_velocity"
    assert "--predictor zero is now called zero_velocity" in capsys.readouterr().err
    assert _parser().parse_args(["run", "--predictor", "constant"]).predictor == "constant_velocity"
    with pytest.raises(SystemExit):
        _parser().parse_args(["run", "--predictor", "zero_velocty"])
    assert "did you mean 'zero_velocity'" in capsys.readouterr().err
    # --zeta is the old spelling of --use-zeta.
    assert _parser().parse_args(["run", "--zeta"]).use_zeta
    assert _parser().parse_args(["run", "--use-zeta"]).use_zeta
