# Names vulture (`vulture hri_gym baselines benchmarks tests .ci/vulture_whitelist.py`) reports as
# unused that are used after all. Parsed by vulture, never run.
# ruff: noqa
_ = object()

# Module-level __getattr__ (PEP 562: lazy attributes).
__getattr__  # benchmarks/__init__.py, hri_gym/humans/prediction/__init__.py
# Documentation held as data.
FINDINGS  # benchmarks/vae_error_analysis.py: the analysis's findings, printed by --findings
# Attributes set on third-party objects (read by the library, not by us).
_.offwidth  # MuJoCo visual settings (envs/scene.py)
_.offheight
_.ambient
_.diffuse
_.coeffs  # pyrealsense2 intrinsics and software-device frames (live/camera/realsense.py)
_.domain
_.frame_number
_.timestamp
_._on_rollout_end  # stable-baselines3 callback hook, called by SB3 (baselines/lagrangian.py)
_._on_training_start  # stable-baselines3 callback hook, called by SB3 (baselines/imitation.py)
_.eps_abs  # piqp solver settings (safety/qp.py)
_.eps_rel
_.preconditioner_reuse_on_update
_.verbose
_.close_connection  # http.server (tests/test_datasets.py)
# Public attributes for users of the live source and stream.
_.latest_frame  # humans/live/source.py: LiveHuman.latest_frame
# Test hooks called by name: a fixture, an HTTP handler's methods, a job run in a subprocess.
standing  # tests/conftest.py
recorded_clips  # tests/conftest.py (skips where the data is absent)
offscreen_rendering  # tests/conftest.py (skips where there is no offscreen GL)
_no_proxy  # tests/test_datasets.py (autouse)
_.log_message  # tests/test_datasets.py
_.do_GET
sleep_job  # tests/hostile/slow_jobs.py
CALM_S  # tests/hostile/test_stream_flood.py: named for the reader
# pytest reads a module's marks by this name.
pytestmark  # tests/test_env_fused.py
