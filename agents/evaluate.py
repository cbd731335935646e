"""Run a policy on fixed episode seeds and collect one record per episode.

A policy is anything with ``reset(env)`` and ``act(obs, env) -> action``: an SB3 model
(:class:`SB3Policy`) or a non-learned planner from :mod:`agents.baselines`; the env, the
policy loading and the episode loop are the rollout layer's (:mod:`agents.rollout`). Episode ``i``
is ``env.reset(seed=seeds[i])``, so every policy evaluated on the same seeds, density and
split faces exactly the same pedestrians, start and goal.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from crowdnav_mif.agents.rollout import (  # noqa: F401  (re-exported: the evaluator's public names)
    END_KEYS,
    FAULT_KEYS,
    EpisodeRecord,
    Policy,
    SB3Policy,
    load_policy,
    require_training_data,
    run_episode,
    run_episodes,
)


def episode_seeds(n: int, start: int = 0) -> list[int]:
    """The benchmark's fixed episode seeds ``start ... start + n - 1``."""
    return list(range(int(start), int(start) + int(n)))


def evaluate_model(
    path: str | Path, n_episodes: int = 100, seed_start: int = 0,
    env_overrides: Mapping[str, Any] | None = None, progress: bool = False,
    torch_threads: int | None = 1,
) -> tuple[list[EpisodeRecord], dict[str, Any]]:
    """Evaluate a saved model on held-out episodes using only what the zip carries.

    The env is the model's training env on split "test" (held-out pedestrians) with
    ``env_overrides`` (e.g. ``{"density": 3}``) laid over it. ``torch_threads`` (None:
    leave torch's setting) is 1 by default: batch-1 inference gains nothing from more
    threads and slows down several-fold on a busy machine.

    A model trained on the Edinburgh data (its metadata's ``data_source``; models saved
    before it was recorded count as Edinburgh-trained when their env is the forum env) is
    never evaluated on the synthetic crowd: without a data directory it is an error.

    Returns:
        (records, metadata of the model plus ``eval_data_source``: the crowd evaluated on).

    Raises:
        DataNotFoundError: the model needs the real data and none is configured.
    """
    import torch

    if torch_threads is not None:
        torch.set_num_threads(int(torch_threads))
    setup = load_policy(path, env_overrides)
    env = setup.make_env()
    meta = {**setup.meta, "eval_data_source": getattr(env.unwrapped, "data_source", None)}
    try:
        records = run_episodes(env, setup.policy, episode_seeds(n_episodes, seed_start),
                               progress=progress)
    finally:
        env.close()
    return records, meta
