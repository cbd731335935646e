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
        # add predicted closest approaches per forecast trajectory (ForecastFeatures)
        "forecast_features": False,
        # replace the forecast by the pedestrians held in place (HeldForecast): the
        # observation layout of a forecast setup without its information (an ablation)
        "held_forecast": False,
        # residual on the MPC planner (agents.residual): {scale: 0.5, planner: {...}};
        # empty = the policy's action is the velocity itself
        "residual": {},
        # warm start by behaviour cloning of the MPC planner (agents.bc.BC_DEFAULTS):
        # {episodes: 200, dagger_rounds: 0, ...}; empty = PPO from a random init
        "bc": {},
        # add the planner's predicted risk of candidate velocities (PlannerCosts):
        # {n_headings: 16, speeds: [0.5, 1.0]} or {}; null = off
        "planner_costs": None,
        # density curriculum (agents.curriculum): {densities: [3, 6, 10], threshold: 0.9,
        # window: 100}; empty = train at env.density throughout
        "curriculum": {},
        # features extractor: "flat" (SB3 CombinedExtractor) | "scaled" | "pedset" | "attention"
        "features": {"type": "flat", "kwargs": {}},
        "ppo": {
            "policy": "MultiInputPolicy",
            "learning_rate": 3.0e-4,
            # "constant" | "linear": linear decay from learning_rate to
            # lr_final_fraction * learning_rate over the run's total_timesteps
            # (stable_baselines3.common.utils.LinearSchedule; a resumed run keeps the schedule)
            "lr_schedule": "constant",
            "lr_final_fraction": 0.0,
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
            "vec_env": "subproc",  # "subproc" | "dummy" | "sharded" (n_workers processes)
            "n_workers": 2,  # processes of vec_env "sharded", each stepping n_envs / n_workers
            "torch_threads": 1,
            "progress_bar": True,
            "tensorboard": True,
            # [env steps, all envs together]; 0: only at the end and on Ctrl-C / SIGTERM
            "checkpoint_freq": 20_000,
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
    cfg = merge_config(default_config(), user, where="agent config")
    validate_agent_config(cfg)
    return cfg


#: numeric keys of the agent config: (integer?, low, high, low allowed)
_NUMBERS: dict[str, tuple[bool, float, float, bool]] = {
    "seed": (True, 0, 2**32 - 1, True),
    "ppo.learning_rate": (False, 0.0, 1.0, False),
    "ppo.lr_final_fraction": (False, 0.0, 1.0, True),
    "ppo.n_steps": (True, 1, 10**6, True),
    "ppo.batch_size": (True, 1, 10**7, True),
    "ppo.n_epochs": (True, 1, 1000, True),
    "ppo.gamma": (False, 0.0, 1.0, False),
    "ppo.gae_lambda": (False, 0.0, 1.0, True),
    "ppo.clip_range": (False, 0.0, 10.0, False),
    "ppo.ent_coef": (False, 0.0, 10.0, True),
    "ppo.vf_coef": (False, 0.0, 100.0, True),
    "ppo.max_grad_norm": (False, 0.0, 1e6, False),
    "train.total_timesteps": (True, 0, 10**10, True),
    "train.n_envs": (True, 1, 256, True),
    "train.torch_threads": (True, 1, 256, True),
    "train.n_workers": (True, 1, 256, True),
    "train.checkpoint_freq": (True, 0, 10**10, True),
    "train.eval_freq": (True, 0, 10**10, True),
    "train.n_eval_episodes": (True, 1, 10**5, True),
    "train.eval_seed": (True, 0, 2**32 - 1, True),
}


def validate_agent_config(cfg: Mapping[str, Any]) -> None:
    """Check values of a merged agent config; errors name the key and the reason.

    Numbers must be finite and in range, switches booleans, names strings. The ``env``
    sub-config stays open here (its keys belong to the env); :func:`validate_env_configs`
    checks it in the parent before any worker process starts.
    """
    from crowdnav_mif.envs.episode import check_int, check_real

    for key, (integer, lo, hi, lo_ok) in _NUMBERS.items():
        node: Any = cfg
        for part in key.split("."):
            node = node[part]
        if integer:
            check_int(key, node, int(lo), int(hi), "an absurd value", where="agent config")
        else:
            check_real(key, node, lo, hi, lo_ok, "an absurd value", where="agent config")
    for key in ("train.progress_bar", "train.tensorboard", "goal_frame", "forecast_features",
                "held_forecast"):
        node = cfg
        for part in key.split("."):
            node = node[part]
        if not isinstance(node, bool):
            raise ConfigError(f"agent config '{key}' must be true or false, got {node!r}")
    if cfg["ppo"]["lr_schedule"] not in ("constant", "linear"):
        raise ConfigError(f"agent config 'ppo.lr_schedule' must be 'constant' or 'linear', "
                          f"got {cfg['ppo']['lr_schedule']!r}")
    if cfg["train"]["vec_env"] not in ("subproc", "dummy", "sharded"):
        raise ConfigError(f"agent config 'train.vec_env' must be 'subproc', 'dummy' or "
                          f"'sharded', got {cfg['train']['vec_env']!r}")
    from crowdnav_mif.agents.bc import bc_config
    from crowdnav_mif.agents.curriculum import curriculum_config

    bc_config(cfg)
    curriculum_config(cfg)
    drop = cfg["drop_observations"]
    if not isinstance(drop, list) or not all(isinstance(d, str) for d in drop):
        raise ConfigError(f"agent config 'drop_observations' must be a list of names, got {drop!r}")


def validate_env_configs(cfg: Mapping[str, Any]) -> None:
    """Check ``env`` and the eval env laid over it (forum env ids only), naming the key."""
    if not str(cfg["env_id"]).startswith("CrowdNavForum"):
        return
    from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv
    from crowdnav_mif.envs.episode import validate_config

    for label, env_cfg in (("env", cfg["env"]), ("eval_env", eval_env_config(cfg))):
        merged = merge_config(CrowdNavForumEnv.default_config(), env_cfg,
                              where=f"agent config {label}")
        try:
            validate_config(merged)
        except ConfigError as exc:
            raise ConfigError(f"agent config {label}: {exc}") from None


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
    out: dict[str, Any] = {"drop_observations": list(config.get("drop_observations", [])),
                           "forecast_subset": dict(config.get("forecast_subset", {})),
                           "goal_frame": bool(config.get("goal_frame", False))}
    # the later options only when set: benchmark cells keyed on these stay as they were
    if config.get("forecast_features", False):
        out["forecast_features"] = True
    if config.get("held_forecast", False):
        out["held_forecast"] = True
    if config.get("planner_costs") is not None:
        out["planner_costs"] = dict(config["planner_costs"])
    if config.get("residual", {}):
        out["residual"] = dict(config["residual"])
    return out
