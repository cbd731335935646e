"""A density curriculum: train in sparse crowds first, denser ones once the policy copes.

Dense crowds are where forecasts matter, and where a fresh policy collides before it
learns to reach the goal. :class:`DensityCurriculum` (an SB3 callback) starts the training
envs at the first density of ``curriculum.densities`` and moves them to the next one when
the success rate of the last ``window`` finished training episodes reaches ``threshold``
(curriculum learning, Bengio et al. 2009; Narvekar et al. 2020 survey it for RL). The level
is written to ``run_dir/curriculum.json`` at each change, so ``--resume`` continues at the
density reached. The evaluation env keeps ``eval_env``'s (or ``env``'s) density throughout.
"""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from crowdnav_mif.config import ConfigError, merge_config
from crowdnav_mif.io import atomic_write

#: ``curriculum`` keys of an agent config; an empty ``curriculum`` means a fixed density
CURRICULUM_DEFAULTS: dict[str, Any] = {
    "densities": [3, 6, 10],  # the levels, in order (overlaid time windows)
    "threshold": 0.9,  # success rate over the window that moves to the next level
    "window": 100,  # finished training episodes the rate is taken over
}


def curriculum_config(config: Mapping[str, Any]) -> dict[str, Any] | None:
    """The resolved ``curriculum`` section of an agent config, or None when it is empty."""
    user = config.get("curriculum") or {}
    if not user:
        return None
    cfg = merge_config(CURRICULUM_DEFAULTS, user, where="agent config curriculum")
    dens = cfg["densities"]
    if (not isinstance(dens, list) or not dens
            or not all(isinstance(d, int) and not isinstance(d, bool) and d >= 1 for d in dens)):
        raise ConfigError(f"agent config 'curriculum.densities' must be a list of integers "
                          f">= 1, got {dens!r}")
    if not 0.0 < float(cfg["threshold"]) <= 1.0:
        raise ConfigError(f"agent config 'curriculum.threshold' must be in (0, 1], "
                          f"got {cfg['threshold']!r}")
    if not isinstance(cfg["window"], int) or cfg["window"] < 1:
        raise ConfigError(f"agent config 'curriculum.window' must be an integer >= 1, "
                          f"got {cfg['window']!r}")
    return cfg


class DensityCurriculum(BaseCallback):
    """Raises the training envs' density level by level (module docstring).

    Args:
        densities: the levels.
        threshold: success rate over ``window`` finished episodes that moves up a level.
        window: episodes the rate is taken over (the window restarts at each level).
        state_path: where the level is kept across ``--resume`` (None: not kept).
    """

    def __init__(self, densities: list[int], threshold: float = 0.9, window: int = 100,
                 state_path: str | Path | None = None) -> None:
        super().__init__()
        self.densities, self.threshold, self.window = list(densities), float(threshold), window
        self.state_path = Path(state_path) if state_path is not None else None
        self.level = 0
        self.history: list[dict[str, Any]] = []
        self.recent: deque[bool] = deque(maxlen=int(window))

    @property
    def density(self) -> int:
        """The current training density."""
        return int(self.densities[self.level])

    def _on_training_start(self) -> None:
        if self.state_path is not None and self.state_path.is_file():
            try:
                state = json.loads(self.state_path.read_text())
                self.level, self.history = int(state["level"]), list(state["history"])
            except (ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"unreadable curriculum state {self.state_path}: {exc}") from None
            if not 0 <= self.level < len(self.densities):
                raise ValueError(f"curriculum state {self.state_path}: level {self.level} is "
                                 f"not one of the {len(self.densities)} configured levels")
        self._apply()

    def _apply(self) -> None:
        self.training_env.env_method("set_density", self.density)
        self.logger.record("curriculum/density", self.density)

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done:
                self.recent.append(bool(info.get("success", False)))
        full = len(self.recent) == self.recent.maxlen
        rate = sum(self.recent) / len(self.recent) if self.recent else 0.0
        if full and rate >= self.threshold and self.level + 1 < len(self.densities):
            self.history.append({"timesteps": int(self.num_timesteps), "from": self.density,
                                 "success": rate})
            self.level += 1
            self.recent.clear()
            self._apply()
            self._save()
        return True

    def _save(self) -> None:
        if self.state_path is None:
            return
        state = {"level": self.level, "density": self.density, "history": self.history}
        with atomic_write(self.state_path, "w") as fh:
            fh.write(json.dumps(state, indent=2) + "\n")


def make_curriculum(config: Mapping[str, Any], run_dir: str | Path) -> DensityCurriculum | None:
    """The agent config's curriculum callback for ``run_dir``, or None without one."""
    cfg = curriculum_config(config)
    if cfg is None:
        return None
    return DensityCurriculum(cfg["densities"], cfg["threshold"], cfg["window"],
                             Path(run_dir) / "curriculum.json")
