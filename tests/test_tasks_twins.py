"""The new tasks' numba twins against real gymnasium, side by side (EXTENSIONS.md E1).

For MountainCar-v0, MountainCarContinuous-v0 and Pendulum-v1: gymnasium plays 1,000
seeds without a physics switch and 1,000 with one (the task's named variants, at the
default step and at an early one), with random actions, hand-made controllers that
reach the goal, and small random tanh networks read out as the evaluator reads them
(first argmax / the E1 Box readout); the twin replays the same actions from the same
seeds, and every observation (bit for bit), reward, termination and truncation must
agree.  Random Box actions also go outside the bounds, so gymnasium's own clipping is
covered.
"""

import zlib

import gymnasium as gym
import numpy as np
import pytest
from episodes import play_gym
from morphoplast.envs import (
    TASKS,
    initial_states,
    physics_phase,
    rollout_actions,
    task_spec,
    variant_params,
)

NEW_TWINS = ("mountaincar", "mountaincar_continuous", "pendulum")


# --- policies: (float32 observation, step, rng, per-episode parameters) -> action ----------


def _net_params(spec, rng):
    """A random one-layer tanh network (float32), as a stand-in for a developed one."""
    w = rng.normal(0.0, rng.uniform(0.5, 20.0), (spec.n_actions, spec.obs_dim)).astype(np.float32)
    b = rng.normal(0.0, 1.0, spec.n_actions).astype(np.float32)
    return w, b


def _readout(spec, out):
    """The evaluator's action readout (EXTENSIONS.md E1)."""
    if not spec.continuous:
        return int(np.argmax(out))
    low, high = spec.bounds_arrays
    return (low + (out.astype(np.float64) + 1.0) / 2.0 * (high - low)).astype(np.float32)


def policy_for(spec, kind, rng):
    if kind == "net":
        w, b = _net_params(spec, rng)
        return lambda obs, t: _readout(spec, np.tanh(w @ obs + b))
    if kind == "random":
        if spec.continuous:
            scale = 1.5 * spec.action_high[0]  # a third of the draws outside the bounds
            return lambda obs, t: rng.uniform(-scale, scale, 1).astype(np.float32)
        return lambda obs, t: int(rng.integers(spec.n_actions))
    if kind == "pump":  # push along the velocity: reaches the goal (MountainCar)
        gain = rng.uniform(0.3, 1.0)
        if spec.name == "pendulum":  # energy pumping with noise
            return lambda obs, t: np.array(
                [np.clip(2.0 * np.sign(obs[2] * obs[0]) + rng.normal(0, 0.5), -2.5, 2.5)],
                dtype=np.float32,
            )
        if spec.continuous:
            return lambda obs, t: np.array([gain if obs[1] >= 0 else -gain], dtype=np.float32)
        return lambda obs, t: 2 if obs[1] >= 0 else 0
    if kind == "bang":  # the action bounds exactly (MountainCarContinuous: +-1.0)
        period = int(rng.integers(5, 40))
        if spec.continuous:
            lo, hi = spec.action_low[0], spec.action_high[0]
            return lambda obs, t: np.array([lo if (t // period) % 2 else hi], dtype=np.float32)
        return lambda obs, t: 0 if (t // period) % 2 else 2
    raise ValueError(kind)


POLICY_KINDS = ("random", "net", "pump", "bang")


def compare_side_by_side(task, seeds, variant=None, switch_step=None):
    """Play every seed on gymnasium, replay on the twin in one batch, compare all steps."""
    spec = task_spec(task)
    rng = np.random.default_rng(zlib.crc32(f"{task} {variant} {switch_step}".encode()))
    played = []
    for i, seed in enumerate(seeds):
        kind = POLICY_KINDS[i % len(POLICY_KINDS)]
        played.append(
            (kind, play_gym(task, seed, policy_for(spec, kind, rng), variant, switch_step))
        )
    longest = max(len(episode.actions) for _, episode in played)
    if spec.continuous:
        actions = np.zeros((len(seeds), longest, spec.n_actions), dtype=np.float32)
    else:
        actions = np.zeros((len(seeds), longest), dtype=np.int64)
    for b, (_, episode) in enumerate(played):
        actions[b, : len(episode.actions)] = episode.actions
    p1, p2, step = variant_params(task, variant, switch_step)
    twin = rollout_actions(task, seeds, actions, p1, p2, step)
    for b, (kind, episode) in enumerate(played):
        label = f"{task} {variant} switch={step} seed={seeds[b]} policy={kind}"
        n = len(episode.actions)
        assert twin.lengths[b] == n, f"{label}: length {twin.lengths[b]} != {n}"
        obs = episode.observations
        differ = np.nonzero(
            (twin.observations[b, : n + 1].view(np.uint32) != obs.view(np.uint32)).any(1)
        )[0]
        assert differ.size == 0, f"{label}: observations differ from step {differ[:1]}"
        assert np.array_equal(twin.rewards[b, :n], episode.rewards), f"{label}: rewards"
        assert np.array_equal(twin.terminated[b, :n], episode.terminated), f"{label}: terminated"
        assert np.array_equal(twin.truncated[b, :n], episode.truncated), f"{label}: truncated"
        phases = episode.phases.tolist()
        assert phases == [physics_phase(t, step) for t in range(1, n + 1)], label
    return twin, step


@pytest.mark.parametrize("task", NEW_TWINS)
def test_twin_matches_gymnasium_on_1000_seeds(task):
    seeds = list(range(10_000, 11_000))
    twin, _ = compare_side_by_side(task, seeds)
    spec = TASKS[task]
    assert (twin.lengths == spec.max_steps).any()
    if task != "pendulum":  # Pendulum never terminates
        assert twin.terminated.any(axis=1).sum() >= 100


@pytest.mark.parametrize("task", NEW_TWINS)
def test_twin_matches_gymnasium_with_switches_on_1000_seeds(task):
    spec = TASKS[task]
    variants = sorted(spec.variants)
    configs = [(v, None) for v in variants] + [(variants[0], 7)]
    per = 1000 // len(configs) + 1
    total = 0
    for k, (variant, step) in enumerate(configs):
        seeds = list(range(20_000 + 1000 * k, 20_000 + 1000 * k + per))
        twin, switch = compare_side_by_side(task, seeds, variant, step)
        total += len(seeds)
        assert (twin.lengths >= switch).sum() >= len(seeds) // 3  # the switch was crossed
    assert total >= 1000


@pytest.mark.parametrize("task", NEW_TWINS)
def test_initial_states_match_reset(task):
    seeds = [*range(300), 42_000_000, 2**31 - 1, 2**40 + 3]
    states, observations = initial_states(task, np.array(seeds))
    env = gym.make(TASKS[task].gym_id)
    for i, seed in enumerate(seeds):
        obs, _ = env.reset(seed=seed)
        assert np.array_equal(observations[i].view(np.uint32), obs.view(np.uint32))
        state = np.asarray(env.unwrapped.state, dtype=np.float64)
        assert np.array_equal(states[i, : state.size], state)


def test_variant_values_are_the_spec():
    """EXTENSIONS.md E1: force x 0.5, gravity x 1.5, m x 2, power x 0.5; the switch steps."""
    mc = gym.make("MountainCar-v0").unwrapped
    mcc = gym.make("MountainCarContinuous-v0").unwrapped
    pd = gym.make("Pendulum-v1").unwrapped
    v = {name: TASKS[name].variants for name in NEW_TWINS}
    assert dict(v["mountaincar"]["force_half"]) == {"force": mc.force * 0.5}
    assert dict(v["mountaincar"]["gravity_1_5x"]) == {"gravity": mc.gravity * 1.5}
    assert dict(v["pendulum"]["mass_2x"]) == {"m": pd.m * 2}
    assert dict(v["pendulum"]["gravity_1_5x"]) == {"g": pd.g * 1.5}
    assert dict(v["mountaincar_continuous"]["power_half"]) == {"power": mcc.power * 0.5}
    steps = {name: TASKS[name].default_switch_step for name in NEW_TWINS}
    assert steps == {"mountaincar": 100, "mountaincar_continuous": 300, "pendulum": 100}
    p1, p2, step = variant_params("pendulum", "mass_2x")
    assert step == 100 and not np.array_equal(p1, p2)
