"""The code's shape: module sizes, and the wheel's package names (issue 17)."""

import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent


def test_no_module_of_the_package_is_over_600_lines() -> None:
    big = {}
    for path in sorted((ROOT / "hri_gym").rglob("*.py")):
        name = path.relative_to(ROOT).as_posix()
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > 600:
            big[name] = n
    assert not big, big


def test_the_wheel_claims_no_generic_top_level_names() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["hatch"]["build"]["targets"]["wheel"]
    assert config["sources"] == {"baselines": "hri_gym/baselines", "benchmarks": "hri_gym/benchmarks"}
    assert set(config["packages"]) == {"hri_gym", "baselines", "benchmarks"}


def test_the_cli_finds_the_bundled_packages_in_a_checkout() -> None:
    from hri_gym.cli import bundled

    # In this checkout the folders are top-level; an installed wheel has hri_gym.benchmarks.
    assert bundled("benchmarks.suite") == "benchmarks.suite"
    assert bundled("baselines.train") == "baselines.train"
    assert bundled("hri_gym.humans.live.app") == "hri_gym.humans.live.app"


def test_benchmarks_reach_the_baselines_in_either_layout() -> None:
    import baselines.rl
    from benchmarks import baselines_module

    assert baselines_module("rl") is baselines.rl


def test_the_old_names_still_work() -> None:
    """Renamed in issue 17: the old names are aliases, the old module a deprecated shim."""
    import importlib

    import pytest

    from hri_gym import safety

    assert safety.VFIFilter is safety.VFIController
    assert safety.ActionFilter is safety.TickController
    from hri_gym.envs.base import HRIEnv

    assert HRIEnv.set_action_filter is HRIEnv.set_tick_controller
    sys.modules.pop("hri_gym.safety.filter", None)
    with pytest.warns(DeprecationWarning, match="hri_gym.safety.vfi"):
        old = importlib.import_module("hri_gym.safety.filter")
    assert old.VFIFilter is old.VFIController is safety.VFIController
    assert old.FilterConfig is safety.FilterConfig
