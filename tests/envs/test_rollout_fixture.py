"""Seeded rollouts match digests recorded before the config schema (behaviour unchanged).

``tests/envs/data/rollouts.json`` holds, per setup and seed, a SHA-256 over every step's
observation arrays, reward terms and episode-end info of a seeded rollout. It was written by
this module (``python -m tests.envs.test_rollout_fixture``) with the untyped-dict config
code; the typed schema must reproduce it bit for bit.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

FIXTURE = Path(__file__).parent / "data" / "rollouts.json"
#: setups covering the config sections: defaults, the unicycle, density, reactive
#: pedestrians, reward weights and the oracle reward source, observation options
SETUPS: dict[str, dict[str, Any]] = {
    "default": {},
    "unicycle-d2-none": {"action_type": "unicycle", "density": 2,
                         "observation": {"predictor": "none", "k_nearest": 4}},
    "reactive-oracle": {"pedestrians": "reactive",
                        "observation": {"predictor": "oracle", "top_n": 2, "n_points": 4},
                        "rewards": {"prediction_intrusion": -20.0,
                                    "prediction_source": "oracle",
                                    "forecast_intrusion": -1.0}},
    "skip3-gamma": {"frame_skip": 3, "v_max": 1.0, "goal_tolerance": 0.5,
                    "rewards": {"progress_gamma": 0.99, "discomfort_distance": 0.4}},
}
SEEDS = (0, 7)
STEPS = 60


def small_crowd():
    """The env tests' hand-made crowd (tests/envs/conftest.py), built without pytest."""
    from crowdnav_mif.envs.crowd import ReplayCrowd, SplitSpec

    from tests.envs.conftest import make_tracks

    tracks = make_tracks(60, "T1", 0) + make_tracks(40, "T2", 1)
    return ReplayCrowd(tracks, split="train", spec=SplitSpec(block_s=60.0))


def digest(setup: str, seed: int) -> str:
    """SHA-256 of a seeded rollout of ``setup`` under seeded random actions."""
    from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

    env = CrowdNavForumEnv(SETUPS[setup], crowd=small_crowd())
    rng = np.random.default_rng(seed)
    h = hashlib.sha256()
    obs, _ = env.reset(seed=seed)
    for _ in range(STEPS):
        for key in sorted(obs):
            h.update(key.encode() + np.ascontiguousarray(obs[key]).tobytes())
        obs, reward, term, trunc, info = env.step(rng.uniform(-1, 1, 2))
        h.update(json.dumps([reward, term, trunc, info], sort_keys=True, default=str).encode())
        if term or trunc:
            obs, _ = env.reset(seed=seed + 1)
    return h.hexdigest()


@pytest.mark.parametrize("setup", sorted(SETUPS))
def test_seeded_rollouts_match_the_recorded_digests(setup):
    pytest.importorskip("pyrvo")
    recorded = json.loads(FIXTURE.read_text(encoding="utf-8"))
    for seed in SEEDS:
        assert digest(setup, seed) == recorded[setup][str(seed)], (setup, seed)


if __name__ == "__main__":
    out = {s: {str(seed): digest(s, seed) for seed in SEEDS} for s in sorted(SETUPS)}
    FIXTURE.write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    print(json.dumps(out, indent=1))
