"""Agent-setup configs: one YAML file per setup (PPO hyperparameters, env config, predictor).

A file may name a ``base`` file (relative to itself) whose values it overrides, so variants
(another predictor, another density) are a few lines, not copies. Command-line overrides use
dotted keys (``--set env.density=3``). Unknown keys raise with their path, except inside the
open-ended sub-configs (``env``, ``eval_env``, ``ppo.policy_kwargs``) whose keys belong to
the environment or to SB3 and are checked there.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from crowdnav_mif.config import ConfigError, load_config_file, merge_config

CONFIG_DIR = Path(__file__).resolve().parent / "configs"


def default_config() -> dict[str, Any]:
    """The full default agent config; every file and override is merged onto it."""
    return {
        "name": "ppo",  # run name; the run directory is <name>-d<density>-s<seed>
        "env_id": "CrowdNavForum-v0",  # anything gym.make accepts (also "module:Id")
        "env": {},  # env config (split, density, action_type, observation, ...): the env checks
        # overrides of `env` for the EvalCallback env: fixed held-out episode seeds of the
        # *train* split, so model selection never sees the test pedestrians of the benchmark
        "eval_env": {"split": "train"},
        "seed": 0,  # seeds SB3/torch and the training envs (env i gets seed + i)
        # Dict observation entries removed before the policy, e.g. ["belief"]
        "drop_observations": [],
        # agent-side forecast reduction (agents.obs_wrappers): {top_n: 2, points: [1, 3, 5, 7]};
        # empty = the full forecast
        "forecast_subset": {},
        # observations and actions in the robot-centred goal-aligned frame (GoalFrame)
        "goal_frame": False,
        # features extractor: "flat" (SB3 CombinedExtractor) | "scaled" | "pedset" | "attention"
        "features": {"type": "flat", "kwargs": {}},
        "ppo": {
            "policy": "MultiInputPolicy",
            "learning_rate": 3.0e-4,
            "n_steps": 512,  # rollout length per env
            "batch_size": 256,
            "n_epochs": 10,
            "gamma": 0.99,
            "gae_lambda": 0.95,
            "clip_range": 0.2,
            "ent_coef": 0.0,
            "vf_coef": 0.5,
            "max_grad_norm": 0.5,
            "policy_kwargs": {},  # e.g. {net_arch: [128, 128]}
            "device": "cpu",
        },
        "train": {
            "total_timesteps": 200_000,
            "n_envs": 2,
            "vec_env": "subproc",  # "subproc" | "dummy"
            "torch_threads": 1,
            "progress_bar": True,
            "tensorboard": True,
            "checkpoint_freq": 20_000,  # [env steps, all envs together]
            "eval_freq": 10_000,  # [env steps, all envs together]; 0 disables evaluation
            "n_eval_episodes": 20,
            "eval_seed": 1_000_000,  # eval episodes use seeds eval_seed ... + n - 1
        },
    }


def set_dotted(config: dict[str, Any], assignment: str) -> None:
    """Apply ``"a.b.c=value"`` (value parsed as YAML) in place; creates missing dicts."""
    if "=" not in assignment:
        raise ConfigError(f"override '{assignment}' is not KEY=VALUE")
    key, raw = assignment.split("=", 1)
    parts = [p for p in key.strip().split(".") if p]
    if not parts:
        raise ConfigError(f"override '{assignment}' has an empty key")
    node = config
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"override '{assignment}': '{part}' is not a mapping")
        node = child
    node[parts[-1]] = yaml.safe_load(raw)


def _read_with_bases(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    path = path.resolve()
    if path in seen:
        raise ConfigError(f"config base cycle through {path}")
    data = load_config_file(path)
    base = data.pop("base", None)
    if base is None:
        return data
    parent = _read_with_bases((path.parent / str(base)), (*seen, path))
    return deep_update(parent, data)


def deep_update(base: Mapping[str, Any], upd: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``base`` with ``upd`` merged in recursively (no key checking)."""
    out = copy.deepcopy(dict(base))
    for k, v in upd.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = deep_update(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def resolve_config_path(name_or_path: str | Path) -> Path:
    """A file path, or the name of a shipped config (``ppo_mif_wlstm`` -> configs/...yaml)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    shipped = CONFIG_DIR / f"{p.name.removesuffix('.yaml')}.yaml"
    if shipped.is_file():
        return shipped
    known = ", ".join(sorted(f.stem for f in CONFIG_DIR.glob("*.yaml")))
    raise ConfigError(f"config file not found: {p} (shipped configs: {known})")


def load_agent_config(
    path: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    assignments: Iterable[str] = (),
) -> dict[str, Any]:
    """Resolve a setup: defaults <- file (with bases) <- overrides <- ``KEY=VALUE`` strings.

    Args:
        path: a YAML/TOML file or a shipped config name; ``None`` for defaults only.
        overrides: a (partial) nested dict.
        assignments: dotted ``KEY=VALUE`` overrides, e.g. ``("env.density=3", "seed=1")``.

    Returns:
        The full resolved config (a new dict).

    Raises:
        ConfigError: a key unknown to :func:`default_config`, named by its path.
    """
    user: dict[str, Any] = {}
    if path is not None:
        user = _read_with_bases(resolve_config_path(path))
    if overrides:
        user = deep_update(user, overrides)
    for a in assignments:
        set_dotted(user, a)
    return merge_config(default_config(), user, where="agent config")


def density_of(config: Mapping[str, Any]) -> int:
    """The env density of a config (1 when the env default applies)."""
    return int(config.get("env", {}).get("density", 1))


def predictor_of(config: Mapping[str, Any]) -> str:
    """The observation predictor of a config (``"none"`` when unset)."""
    obs = config.get("env", {}).get("observation", {})
    return str(obs.get("predictor", "none")) if isinstance(obs, Mapping) else "none"


def run_name(config: Mapping[str, Any]) -> str:
    """``<name>-d<density>-s<seed>``: the run directory name of a config."""
    return f"{config['name']}-d{density_of(config)}-s{int(config['seed'])}"


def eval_env_config(config: Mapping[str, Any], **extra: Any) -> dict[str, Any]:
    """The EvalCallback env config: ``env`` with ``eval_env`` and ``extra`` laid over it."""
    return deep_update(deep_update(dict(config["env"]), config.get("eval_env", {})), extra)


def heldout_env_config(config: Mapping[str, Any], **extra: Any) -> dict[str, Any]:
    """The benchmark env config: ``env`` on split "test" (held-out pedestrians) + ``extra``."""
    return deep_update(deep_update(dict(config["env"]), {"split": "test"}), extra)


def obs_options(config: Mapping[str, Any]) -> dict[str, Any]:
    """The agent-side observation options of a config, as keyword arguments of make_env."""
    return {"drop_observations": list(config.get("drop_observations", [])),
            "forecast_subset": dict(config.get("forecast_subset", {})),
            "goal_frame": bool(config.get("goal_frame", False))}
