"""One gymnasium episode recorded step by step: what the twin tests replay and compare."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from morphoplast.envs import make_env


@dataclass
class Episode:
    observations: np.ndarray  # float32 (L + 1, obs_dim), reset observation first
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    actions: np.ndarray  # int64 (L,) for a Discrete task, float32 (L, k) for a Box
    phases: np.ndarray  # info["phase"] per step (all 1 without a variant)


def play_gym(task, seed, policy, variant=None, switch_step=None) -> Episode:
    """One episode of the real gymnasium env; ``policy(obs, t)`` gives step t's action."""
    env = make_env(task, variant, switch_step)
    obs, _ = env.reset(seed=seed)
    observations, rewards, terms, truncs, actions, phases = [obs], [], [], [], [], []
    while True:
        action = policy(obs, len(actions))
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        terms.append(terminated)
        truncs.append(truncated)
        actions.append(action)
        phases.append(info.get("phase", 1))
        if terminated or truncated:
            break
    env.close()
    return Episode(
        np.array(observations, dtype=np.float32),
        np.array(rewards, dtype=np.float64),
        np.array(terms),
        np.array(truncs),
        np.array(actions),
        np.array(phases),
    )
