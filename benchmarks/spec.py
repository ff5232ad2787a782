"""Experiment files (``benchmarks/experiments/*.toml``): loading, validation, expansion to episodes.

An experiment file holds (every field checked; an unknown or mistyped one is a clear error):

- ``title``, ``note`` (text), ``env`` (a registered id), ``policy`` (``"go_to_target"`` |
  ``"pick_place"``), ``duration`` and ``quick_duration`` (simulated seconds), ``headline``
  (metric columns the tables show), optionally ``seeds`` (default count) and ``env_options``
  (keyword arguments of the env, e.g. ``target``);
- ``[scenario]``: ``name`` (a scripted scenario, or ``"recorded"``: see :data:`RECORDED`),
  ``params`` / ``quick_params`` (overrides);
- ``[filter]``: defaults of every condition (see :data:`CONDITION_KEYS`);
- ``[[axis]]``: ``name`` and ``levels``; the conditions are the product of the axes' levels,
  each level a ``label`` plus condition keys, merged in axis order.

The ``people`` axis (a condition key): ``"scripted"`` (the default: the scenario's procedural
person), ``"recorded"`` (a recorded clip in the scene: the top-level ``[recorded]`` table holds
``clips`` and the other :class:`~hri_gym.humans.recorded.RecordedHuman` params, a condition's
``recorded_params`` override them, e.g. the ``position`` of its scene; seed ``i`` replays clip
``i mod n``) or ``"perceived"`` (the scripted person seen through the perception model
calibrated on real footage, :func:`hri_gym.humans.perception.calibrated`; ``perception``
changes it: ``noise`` (times the calibrated noise), ``latency`` (s), ``drop_rate``,
``joint_loss_rate``, ``covered`` (``[[start, end], ...]`` s)).

A condition may also pick the safety ``method`` (``"vfi"``, the default; ``"none"``,
``"potential_field"``, ``"separation_monitoring"``, with ``method_options``), its own ``env``,
``policy``, ``duration`` and ``quick_duration`` (so one experiment spans both tasks), and an RL
policy: ``policy = "agent"`` with ``agent`` (``"sac"`` | ``"ppo"`` | ``"ppo_lag"`` | ``"ppo_bc"``) and ``trained_with``
(``"none"`` | ``"vfi"``), the shipped ``baselines/policies/<task>-<agent>-<trained_with>-s<seed>.zip``
(every policy seed shipped runs every episode seed; the unseeded ``...-<trained_with>.zip`` of
before when no seeded file is there).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hri_gym.constants import REGIONS
from hri_gym.humans.prediction.registry import PREDICTORS
from hri_gym.safety.vfi import ON_INFEASIBLE
from hri_gym.validation import did_you_mean

EXPERIMENTS_DIR = Path(__file__).parent / "experiments"
#: Bump when a change of the runner or the metrics makes stored episodes stale.
SUITE_VERSION = 4

PEOPLE = ("scripted", "recorded", "perceived")
#: Keys of a condition's ``perception`` table, with their types.
PERCEPTION_KEYS: dict[str, Any] = {
    "noise": (int, float),
    "latency": (int, float),
    "drop_rate": (int, float),
    "joint_loss_rate": (int, float),
    "covered": list,
}
POLICIES = ("go_to_target", "pick_place", "agent")
METHOD_NAMES = ("vfi", "none", "potential_field", "separation_monitoring")
AGENTS = ("sac", "ppo", "ppo_lag", "ppo_bc")
TRAINED_WITH = ("none", "vfi")

TOP_KEYS = {
    "title": str,
    "note": str,
    "env": str,
    "policy": str,
    "duration": (int, float),
    "quick_duration": (int, float),
    "headline": list,
    "seeds": int,
    "quick_seeds": int,
    "env_options": dict,
    "scenario": dict,
    "filter": dict,
    "axis": list,
    "recorded": dict,
}
REQUIRED = ("title", "env", "policy", "duration", "scenario", "filter")
SCENARIO_KEYS = {"name": str, "params": dict, "quick_params": dict}
#: Keys a condition (``[filter]`` or an axis level) may set, with their types.
CONDITION_KEYS: dict[str, Any] = {
    "predictor": str,
    "k_sigma": (int, float),
    "eta_d": (int, float),
    "jacobians": int,
    "entities": list,
    "zeta": bool,
    "on_infeasible": str,
    "d_safe": dict,
    "scenario": str,
    "params": dict,
    "quick_params": dict,
    "method": str,
    "method_options": dict,
    "env": str,
    "policy": str,
    "duration": (int, float),
    "quick_duration": (int, float),
    "agent": str,
    "trained_with": str,
    "people": str,
    "perception": dict,
    "recorded_params": dict,
}
CONDITION_DEFAULTS: dict[str, Any] = {
    "method": "vfi",
    "predictor": "none",
    "k_sigma": 0.0,
    "eta_d": 1.0,
    "jacobians": 3,
    "entities": ["ee"],
    "zeta": False,
    "on_infeasible": "relax",
    "people": "scripted",
}

#: A scenario of recorded clips: ``params.clips`` lists them, seed ``i`` replays clip ``i mod n``
#: (the other params go to :class:`~hri_gym.humans.recorded.RecordedHuman`).
RECORDED = "recorded"
RECORDED_PREFIXES = ("buetepage/", "thumm/")

DEFAULT_SEEDS = 10
DEFAULT_QUICK_SEEDS = 1


class ExperimentError(ValueError):
    """An experiment file or name that cannot be used."""


def _load_toml(path: Path) -> dict[str, Any]:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as err:
        raise ExperimentError(f"{path}: not valid TOML: {err}") from None


def _check_type(where: str, key: str, value: Any, kind: Any) -> None:
    ok = isinstance(value, kind) and not (kind in (int, (int, float)) and isinstance(value, bool))
    if not ok:
        names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise ExperimentError(f"{where}: field {key!r} must be {names}; got {value!r}")


def _check_keys(where: str, data: dict[str, Any], allowed: dict[str, Any]) -> None:
    for key, value in data.items():
        if key not in allowed:
            hint = did_you_mean(key, allowed)
            raise ExperimentError(
                f"{where}: unknown field {key!r}{hint}; allowed: {', '.join(allowed)}"
            )
        _check_type(where, key, value, allowed[key])


def _check_condition(where: str, cond: dict[str, Any]) -> None:
    _check_keys(where, cond, CONDITION_KEYS)
    if "predictor" in cond and cond["predictor"] not in PREDICTORS:
        raise ExperimentError(
            f"{where}: predictor must be one of {PREDICTORS}; got {cond['predictor']!r}"
        )
    for key, options in (
        ("method", METHOD_NAMES), ("policy", POLICIES), ("agent", AGENTS), ("trained_with", TRAINED_WITH),
        ("on_infeasible", ON_INFEASIBLE),
    ):
        if key in cond and cond[key] not in options:
            raise ExperimentError(f"{where}: {key} must be one of {options}; got {cond[key]!r}")
    for key in ("duration", "quick_duration"):
        if key in cond and not cond[key] > 0:
            raise ExperimentError(f"{where}: {key} must be > 0 s; got {cond[key]!r}")
    if "env" in cond:
        import gymnasium as gym

        import hri_gym  # noqa: F401  (registers the envs)

        if cond["env"] not in gym.registry:
            raise ExperimentError(f"{where}: unknown env {cond['env']!r}")
    if "jacobians" in cond and cond["jacobians"] not in (1, 3):
        raise ExperimentError(f"{where}: jacobians must be 1 or 3; got {cond['jacobians']!r}")
    if "d_safe" in cond:
        for r, v in cond["d_safe"].items():
            if r not in REGIONS:
                raise ExperimentError(
                    f"{where}: d_safe has unknown region {r!r}; regions are {REGIONS}"
                )
            _check_type(where, f"d_safe.{r}", v, (int, float))
            if v < 0:
                raise ExperimentError(f"{where}: d_safe.{r} must be >= 0 m; got {v!r}")
    if "entities" in cond and not all(isinstance(e, str) for e in cond["entities"]):
        raise ExperimentError(
            f"{where}: entities must be a list of names; got {cond['entities']!r}"
        )
    if "people" in cond and cond["people"] not in PEOPLE:
        raise ExperimentError(f"{where}: people must be one of {PEOPLE}; got {cond['people']!r}")
    if "perception" in cond:
        _check_perception(where, cond["perception"])
    if "scenario" in cond and cond["scenario"] != RECORDED:
        from hri_gym.humans.scripted import SCENARIOS

        if cond["scenario"] not in SCENARIOS:
            raise ExperimentError(
                f"{where}: unknown scenario {cond['scenario']!r}; scenarios: "
                f"{', '.join(SCENARIOS)}, {RECORDED}"
            )
    if cond.get("scenario") == RECORDED:
        clips = cond.get("params", {}).get("clips")
        if not (isinstance(clips, list) and clips and all(isinstance(c, str) and c.startswith(RECORDED_PREFIXES) for c in clips)):
            raise ExperimentError(
                f"{where}: scenario {RECORDED!r} needs params.clips, a list of clip names "
                "('buetepage/<action>/<stream>' or 'thumm/<task>/<n>'; `hri-gym data list`)"
            )


def _check_perception(where: str, table: dict[str, Any]) -> None:
    _check_keys(f"{where} perception", table, PERCEPTION_KEYS)
    for key in ("noise", "latency"):
        if key in table and not table[key] >= 0:
            raise ExperimentError(f"{where}: perception.{key} must be >= 0; got {table[key]!r}")
    for key in ("drop_rate", "joint_loss_rate"):
        if key in table and not 0 <= table[key] < 1:
            raise ExperimentError(f"{where}: perception.{key} must be a probability in [0, 1); got {table[key]!r}")
    for item in table.get("covered", []):
        if not (isinstance(item, list) and len(item) == 2 and all(isinstance(v, (int, float)) for v in item)
                and item[1] > item[0]):
            raise ExperimentError(f"{where}: perception.covered must list [start, end] pairs (s, start < end); got {item!r}")


def _check_recorded_table(where: str, table: dict[str, Any]) -> None:
    import inspect

    from hri_gym.humans.recorded import RecordedHuman

    params = inspect.signature(RecordedHuman.__init__).parameters
    allowed: dict[str, Any] = {"clips": list, **{k: object for k in params if k not in ("self", "clip", "data_dir", "floor_z")}}
    _check_keys(where, table, allowed)
    clips = table.get("clips")
    if not (isinstance(clips, list) and clips and all(isinstance(c, str) and c.startswith(RECORDED_PREFIXES) for c in clips)):
        raise ExperimentError(
            f"{where}: [recorded] needs clips, a list of clip names "
            "('buetepage/<action>/<stream>' or 'thumm/<task>/<n>'; `hri-gym data list`)"
        )


@dataclass(frozen=True)
class Condition:
    """One combination of axis levels: ``label`` and the merged settings."""

    label: str
    settings: dict[str, Any]


@dataclass
class Experiment:
    """A validated experiment file."""

    name: str
    path: Path
    title: str
    env: str
    policy: str
    duration: float
    quick_duration: float
    scenario: dict[str, Any]
    conditions: list[Condition]
    headline: list[str] = field(default_factory=list)
    note: str = ""
    seeds: int = DEFAULT_SEEDS
    quick_seeds: int = DEFAULT_QUICK_SEEDS
    env_options: dict[str, Any] = field(default_factory=dict)
    recorded: dict[str, Any] = field(default_factory=dict)


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate one experiment file.

    Raises:
        ExperimentError: on a missing file, bad TOML, an unknown or mistyped field.
    """
    path = Path(path)
    if not path.is_file():
        raise ExperimentError(f"no experiment file {path}")
    data = _load_toml(path)
    where = str(path)
    _check_keys(where, data, TOP_KEYS)
    for key in REQUIRED:
        if key not in data:
            raise ExperimentError(f"{where}: missing required field {key!r}")
    if data["policy"] not in POLICIES:
        raise ExperimentError(f"{where}: policy must be one of {POLICIES}; got {data['policy']!r}")
    import gymnasium as gym

    import hri_gym  # noqa: F401  (registers the envs)

    if data["env"] not in gym.registry:
        raise ExperimentError(f"{where}: unknown env {data['env']!r}")
    for key in ("duration", "quick_duration"):
        if key in data and not data[key] > 0:
            raise ExperimentError(f"{where}: {key} must be > 0 s; got {data[key]!r}")
    scen = data["scenario"]
    _check_keys(f"{where} [scenario]", scen, SCENARIO_KEYS)
    if "name" not in scen:
        raise ExperimentError(f"{where} [scenario]: missing required field 'name'")
    _check_condition(f"{where} [scenario]", {"scenario": scen["name"]})
    _check_condition(f"{where} [filter]", data["filter"])
    axes = data.get("axis", [])
    level_lists: list[list[tuple[str, dict[str, Any]]]] = []
    for i, axis in enumerate(axes):
        aw = f"{where} [[axis]] #{i + 1}"
        if not isinstance(axis, dict):
            raise ExperimentError(f"{aw}: must be a table with 'name' and 'levels'")
        _check_keys(aw, axis, {"name": str, "levels": list})
        if not axis.get("levels"):
            raise ExperimentError(f"{aw}: needs a non-empty 'levels' list")
        levels = []
        for j, level in enumerate(axis["levels"]):
            lw = f"{aw} level #{j + 1}"
            if not isinstance(level, dict) or not isinstance(level.get("label"), str):
                raise ExperimentError(f"{lw}: each level is a table with a 'label' (text)")
            body = {k: v for k, v in level.items() if k != "label"}
            _check_condition(lw, body)
            levels.append((level["label"], body))
        level_lists.append(levels)
    conditions = []
    for combo in itertools.product(*level_lists) if level_lists else [()]:
        settings = {**copy.deepcopy(CONDITION_DEFAULTS), **copy.deepcopy(data["filter"])}
        for _, body in combo:
            settings.update(copy.deepcopy(body))
        label = "/".join(lab for lab, _ in combo) or "default"
        conditions.append(Condition(label, settings))
    for cond in conditions:
        if cond.settings.get("policy", data["policy"]) == "agent" and "agent" not in cond.settings:
            raise ExperimentError(f"{where}: condition {cond.label!r} has policy 'agent' but no 'agent' ({', '.join(AGENTS)})")
    if "recorded" in data:
        _check_recorded_table(f"{where} [recorded]", data["recorded"])
    for cond in conditions:
        if "recorded_params" in cond.settings:
            _check_recorded_table(f"{where} condition {cond.label!r} recorded_params",
                                  {"clips": ["buetepage/"], **cond.settings["recorded_params"]})
    for cond in conditions:
        if cond.settings.get("people") == "recorded" and "recorded" not in data:
            raise ExperimentError(
                f"{where}: condition {cond.label!r} has people 'recorded' but the file has no "
                "[recorded] table with the clips"
            )
        if "perception" in cond.settings and cond.settings.get("people") != "perceived":
            raise ExperimentError(f"{where}: condition {cond.label!r} sets perception but people is not 'perceived'")
    labels = [c.label for c in conditions]
    if len(set(labels)) != len(labels):
        raise ExperimentError(f"{where}: condition labels repeat: {labels}")

    exp = Experiment(
        name=path.stem,
        path=path,
        title=data["title"],
        env=data["env"],
        policy=data["policy"],
        duration=float(data["duration"]),
        quick_duration=float(data.get("quick_duration", data["duration"])),
        scenario=scen,
        conditions=conditions,
        headline=list(data.get("headline", [])),
        note=data.get("note", ""),
        seeds=int(data.get("seeds", DEFAULT_SEEDS)),
        quick_seeds=int(data.get("quick_seeds", DEFAULT_QUICK_SEEDS)),
        env_options=dict(data.get("env_options", {})),
        recorded=dict(data.get("recorded", {})),
    )
    for h in exp.headline:
        if not isinstance(h, str):
            raise ExperimentError(f"{where}: headline entries must be metric names; got {h!r}")
    return exp


def experiment_names(folder: Path = EXPERIMENTS_DIR) -> list[str]:
    """Names of the experiments in ``folder``, in the suite's order."""
    order = ["prediction", "jacobians", "entities", "pick-place", "baselines", "faults"]
    names = sorted(p.stem for p in folder.glob("*.toml"))
    return [n for n in order if n in names] + [n for n in names if n not in order]


def resolve(name: str, folder: Path = EXPERIMENTS_DIR) -> Experiment:
    """An experiment by name (a file in ``folder``) or by path to a ``.toml`` file."""
    p = Path(name)
    if p.suffix == ".toml":
        return load_experiment(p)
    names = experiment_names(folder)
    if name not in names:
        hint = did_you_mean(name, names)
        raise ExperimentError(
            f"unknown experiment {name!r}{hint}; choose from: {', '.join(names)}, all, perf"
        )
    return load_experiment(folder / f"{name}.toml")


def episode_specs(
    exp: Experiment, seeds: list[int], quick: bool, series_seed: int | None
) -> list[dict[str, Any]]:
    """The episodes of ``exp``: one plain, JSON-able dict per (condition, seed), with its ``key``."""
    specs = []
    for cond in exp.conditions:
        s = cond.settings
        scenario = s.get("scenario", exp.scenario["name"])
        # The [scenario] table's overrides belong to its scenario, not to another a level picks.
        own = scenario == exp.scenario["name"]
        params = dict(exp.scenario.get("params", {})) if own else {}
        params.update(s.get("params", {}))
        if quick:
            params.update(exp.scenario.get("quick_params", {}) if own else {})
            params.update(s.get("quick_params", {}))
        if quick:
            duration = s.get("quick_duration", s.get("duration", exp.quick_duration))
        else:
            duration = s.get("duration", exp.duration)
        policy = s.get("policy", exp.policy)
        people = s["people"]
        if people == "recorded":
            scenario = RECORDED
            params = {**exp.recorded, **s.get("recorded_params", {})}
        elif scenario == RECORDED:
            people = "recorded"
        perception = dict(s.get("perception", {})) if people == "perceived" else None
        if perception is not None:
            # A new calibration is a new episode, not a stored result.
            perception["calibration"] = _calibration_digest()
        # RL rows: every shipped policy seed meets every person seed (mean ± std over both).
        agent_seeds = _agent_seeds(s.get("env", exp.env), s) if policy == "agent" else [None]
        for seed, agent_seed in ((x, a) for x in seeds for a in agent_seeds):
            name, human_params = scenario, params
            if scenario == RECORDED:
                clips = params["clips"]
                name = clips[seed % len(clips)]
                human_params = {k: v for k, v in params.items() if k != "clips"}
            spec = {
                "experiment": exp.name,
                "condition": cond.label,
                "env": s.get("env", exp.env),
                "env_options": exp.env_options,
                "policy": policy,
                "method": s["method"],
                "method_options": dict(s.get("method_options", {})),
                "agent": s.get("agent") if policy == "agent" else None,
                "trained_with": s.get("trained_with", "none") if policy == "agent" else None,
                # A retrained policy is a new episode, not a stored result.
                "agent_file": _agent_digest(s.get("env", exp.env), s, agent_seed) if policy == "agent" else None,
                "scenario": name,
                "scenario_params": human_params,
                "people": people,
                "perception": perception,
                "duration": float(duration),
                "predictor": s["predictor"],
                "k_sigma": float(s["k_sigma"]),
                "eta_d": float(s["eta_d"]),
                "jacobians": int(s["jacobians"]),
                "entities": list(s["entities"]),
                "zeta": bool(s["zeta"]),
                "on_infeasible": str(s["on_infeasible"]),
                "d_safe": {r: float(s.get("d_safe", {}).get(r, 0.0)) for r in REGIONS}
                if "d_safe" in s
                else None,
                "seed": int(seed),
                "series": seed == series_seed,
                "version": SUITE_VERSION,
            }
            if agent_seed is not None:
                spec["agent_seed"] = int(agent_seed)
            spec["key"] = spec_key(spec)
            specs.append(spec)
    return specs


def _calibration_digest() -> str:
    """SHA-256 (first 12 hex digits) of the perception calibration file."""
    from importlib import resources

    from hri_gym.humans.perception import CALIBRATION_FILE

    data = resources.files("hri_gym").joinpath(CALIBRATION_FILE).read_bytes()
    return hashlib.sha256(data).hexdigest()[:12]


def _agent_seeds(env_id: str, settings: dict[str, Any]) -> list[int | None]:
    """The shipped policy seeds of a condition's agent (``[None]``: the unseeded file, or none)."""
    from . import baselines_module

    rl = baselines_module("rl")
    return rl.policy_seeds(rl.task_of(env_id), settings["agent"], settings.get("trained_with", "none")) or [None]


def _agent_digest(env_id: str, settings: dict[str, Any], seed: int | None = None) -> str | None:
    """SHA-256 (first 16 hex digits) of the shipped policy a condition uses, None if absent."""
    from . import baselines_module

    rl = baselines_module("rl")
    path = rl.policy_path(rl.task_of(env_id), settings["agent"], settings.get("trained_with", "none"), seed=seed)
    if not path.is_file():
        return None
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def spec_key(spec: dict[str, Any]) -> str:
    """A stable hash of an episode's configuration and seed (its result file's name)."""
    body = {k: v for k, v in spec.items() if k != "key"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"))
    return f"{spec['experiment']}-{hashlib.sha256(text.encode()).hexdigest()[:16]}"
