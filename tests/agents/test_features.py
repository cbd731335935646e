"""The ego-attention extractor: masked pedestrians, padding invariance, training round trip."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from crowdnav_mif.agents.features import EgoAttentionExtractor
from gymnasium import spaces

K, N, H = 5, 2, 3


def _space() -> spaces.Dict:
    box = lambda n, lo=-30.0, hi=30.0: spaces.Box(lo, hi, (n,), np.float32)  # noqa: E731
    return spaces.Dict({
        "robot": box(7), "pedestrians": box(K * 4), "pedestrians_mask": box(K, 0.0, 1.0),
        "forecast": box(K * N * H * 2), "forecast_prob": box(K * N, 0.0, 1.0),
        "belief": box(K * 34, 0.0, 1.0),
    })


def _obs(rng: np.random.Generator, n_present: int, b: int = 1) -> dict[str, torch.Tensor]:
    sp = _space()
    out = {k: torch.as_tensor(rng.uniform(-1, 1, (b, *s.shape)).astype(np.float32))
           for k, s in sp.spaces.items()}
    mask = np.zeros((b, K), np.float32)
    mask[:, :n_present] = 1.0
    out["pedestrians_mask"] = torch.as_tensor(mask)
    return out


@pytest.fixture
def ext() -> EgoAttentionExtractor:
    torch.manual_seed(0)
    return EgoAttentionExtractor(_space(), hidden=16, heads=4).eval()


def test_padding_never_changes_the_output(ext) -> None:
    rng = np.random.default_rng(0)
    obs = _obs(rng, n_present=3)
    ref = ext(obs)
    for key, width in (("pedestrians", 4), ("forecast", N * H * 2), ("forecast_prob", N),
                       ("belief", 34)):
        junk = {k: v.clone() for k, v in obs.items()}
        junk[key].reshape(1, K, width)[:, 3:] = 1e3  # whatever sits in absent slots
        assert torch.allclose(ext(junk), ref, atol=1e-6)


def test_present_slots_are_permutation_invariant_and_matter(ext) -> None:
    rng = np.random.default_rng(1)
    obs = _obs(rng, n_present=3)
    ref = ext(obs)
    perm = [2, 0, 1, 3, 4]
    widths = {"pedestrians": 4, "forecast": N * H * 2, "forecast_prob": N, "belief": 34,
              "pedestrians_mask": 1}
    moved = {k: (v.reshape(1, K, widths[k])[:, perm].reshape(v.shape) if k in widths else v)
             for k, v in obs.items()}
    assert torch.allclose(ext(moved), ref, atol=1e-5)
    changed = {k: v.clone() for k, v in obs.items()}
    changed["pedestrians"][0, :4] += 2.0  # a present pedestrian moves: the output changes
    assert not torch.allclose(ext(changed), ref, atol=1e-4)


def test_no_pedestrian_gives_zero_attention_and_finite_output(ext) -> None:
    out = ext(_obs(np.random.default_rng(2), n_present=0, b=3))
    assert out.shape == (3, 32) and torch.isfinite(out).all()
    assert torch.all(out[:, 16:] == 0)


def test_heads_must_divide_hidden() -> None:
    with pytest.raises(ValueError, match="hidden \\(10\\) must be a multiple of heads \\(4\\)"):
        EgoAttentionExtractor(_space(), hidden=10, heads=4)


def test_attention_policy_trains_saves_and_loads(tmp_path) -> None:
    from crowdnav_mif.agents.artifact import load_model
    from crowdnav_mif.agents.config import load_agent_config
    from crowdnav_mif.agents.train import train
    from standin_env import STANDIN, for_standin

    cfg = load_agent_config("ppo_cv", overrides={
        "env_id": STANDIN, "env": {"observation": {"predictor": "cv"}, "density": 1},
        "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1,
                "policy_kwargs": {"net_arch": [16]}},
        "train": {"total_timesteps": 128, "n_envs": 2, "vec_env": "dummy",
                  "progress_bar": False, "tensorboard": False, "checkpoint_freq": 0,
                  "eval_freq": 0},
        "features": {"type": "attention", "kwargs": {"hidden": 8, "heads": 2}},
    })
    features = cfg["features"]
    for_standin(cfg)
    cfg["features"] = features
    res = train(cfg, out_dir=tmp_path)
    model, _ = load_model(res.final_model)
    ext = model.policy.features_extractor
    assert isinstance(ext, EgoAttentionExtractor) and ext.features_dim == 16
    obs = {k: torch.as_tensor(np.stack([s.sample()] * 2)) for k, s in
           model.observation_space.spaces.items()}
    assert torch.isfinite(ext(obs)).all()
