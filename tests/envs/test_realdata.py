from __future__ import annotations

import numpy as np
import pytest
from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv


@pytest.mark.realdata
@pytest.mark.parametrize("split", ["train", "test"])
def test_replay_of_a_real_day(data_dir, split):
    env = CrowdNavForumEnv({"data": str(data_dir), "days": ["24Aug"], "split": split,
                            "observation": {"predictor": "oracle"}}, crowd="replay")
    assert env.crowd_source.source == "edinburgh"
    obs, _ = env.reset(seed=0)
    assert obs["pedestrians_mask"].sum() >= 1  # windows start with a pedestrian present
    rng = np.random.default_rng(0)
    ends, seen = 0, 0
    for _ in range(400):
        obs, _, term, trunc, info = env.step(rng.uniform(-1, 1, 2))
        assert env.observation_space.contains(obs)
        seen += int(obs["pedestrians_mask"].sum() > 0)
        if term or trunc:
            ends += 1
            assert 0.0 <= info["intrusion_ratio"] <= 1.0
            obs, _ = env.reset()
    assert ends >= 1 and seen > 50
    # the pedestrians of one split never appear in the other
    env_other = CrowdNavForumEnv({"data": str(data_dir), "days": ["24Aug"],
                                  "split": "test" if split == "train" else "train",
                                  "observation": {"predictor": "none"}})

    def ids(e):
        return {d.tracks[i].track_id for d, m in zip(e.crowd_source.days,
                                                     e.crowd_source._members, strict=True)
                for i in m}

    assert not ids(env) & ids(env_other)
