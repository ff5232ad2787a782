"""The smaller probes of issue 12: CLI seed, PickPlace's place point, complex actions, a
"human" render mode, Ctrl-C in the benchmark pool."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hri_gym  # noqa: F401  (registers the envs)
from hri_gym.cli import main

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("seed", ["-5", "1.5", "x"])
def test_a_bad_run_seed_is_a_clear_error_not_a_traceback(seed, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["run", "--seed", seed, "--no-video", "--out", str(tmp_path)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "argument --seed: must be" in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("place", "message"),
    [
        ((3.0, 3.0, 3.0), r"place \[3.0, 3.0, 3.0\]: target .* out of the Panda's reach"),
        ((0.4, -0.5, -0.3), r"place \[0.4, -0.5, -0.3\] must be more than the cube's half size .* table"),
        ((0.6, 0.5, 0.4), r"place \[0.6, 0.5, 0.4\] is 0.000 m from pick .* at least 0.1 m apart"),
        ((0.62, 0.5, 0.4), r"is 0.020 m from pick"),
    ],
)
def test_pick_place_checks_place_as_it_checks_pick(place, message):
    with pytest.raises(ValueError, match=message):
        gym.make("hri_gym/PickPlace-v0", place=place)


def test_pick_place_takes_a_reachable_place():
    env = gym.make("hri_gym/PickPlace-v0", place=(0.5, 0.0, 0.3))
    assert np.allclose(env.unwrapped.props.place, (0.5, 0.0, 0.3))
    env.close()


@pytest.mark.parametrize("action", [np.array([0.1 + 1j, 0.0, 0.0]), [0.1 + 0j, 0.0, 0.0]])
def test_a_complex_action_is_refused_and_the_robot_not_moved(action):
    env = gym.make("hri_gym/StaticTarget-v0")
    env.reset(seed=0)
    q = env.unwrapped.q.copy()
    with pytest.raises(ValueError, match="action must be real numbers"):
        env.step(action)
    assert np.array_equal(env.unwrapped.q, q)
    env.close()


@pytest.mark.parametrize("env_id", ["hri_gym/StaticTarget-v0", "hri_gym/PickPlace-v0"])
def test_render_mode_human_gives_our_error_not_pygames(env_id):
    with pytest.raises(ValueError, match=r"render_mode='human' \(a window\) is not supported: use render_mode='rgb_array'"):
        gym.make(env_id, render_mode="human")


def test_registered_envs_still_make_with_rgb_array_and_none():
    for mode in (None, "rgb_array"):
        env = gym.make("hri_gym/StaticTarget-v0", render_mode=mode)
        assert env.render_mode == mode
        env.close()


_CTRL_C_SCRIPT = textwrap.dedent("""
    import signal
    import sys
    # What a terminal's Python has: Ctrl-C raises KeyboardInterrupt. A test run started in the
    # background by a non-interactive shell (nohup ... &) inherits SIGINT ignored (POSIX), and
    # Python then keeps it ignored; the pool's Ctrl-C path is what is tested, so restore it.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.path[:0] = [{root!r}, {here!r}]
    from benchmarks.runner import _execute_pool
    from slow_jobs import sleep_job

    if __name__ == "__main__":
        specs = [{{"key": "short0", "seconds": 0.2}}, {{"key": "short1", "seconds": 0.3}}]
        specs += [{{"key": f"long{{i}}", "seconds": 120}} for i in range(4)]
        try:
            _execute_pool(specs, 2, lambda r: print("kept", r["key"], flush=True), run=sleep_job)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
""")


def test_ctrl_c_in_the_benchmark_pool_exits_fast_and_keeps_finished_episodes(tmp_path):
    script = tmp_path / "bench_ctrl_c.py"
    script.write_text(_CTRL_C_SCRIPT.format(root=str(ROOT), here=str(Path(__file__).parent)))
    # Its own process group, signalled as a terminal's Ctrl-C signals all of it, workers included.
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        kept = [proc.stdout.readline().strip() for _ in range(2)]
        assert kept == ["kept short0", "kept short1"]
        time.sleep(1.0)  # the two workers are now inside 120 s episodes
        sent = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert out.strip().splitlines()[-1] == "interrupted"
    assert took < 30.0, f"{took:.1f} s from Ctrl-C to exit (the episodes take 120 s)"
