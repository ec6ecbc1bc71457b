"""The numba twins against the real gymnasium envs, and the PhysicsSwitch wrapper.

Twin and gymnasium are driven side by side: gymnasium plays an episode with
some policy (random, constant, alternating, controllers that keep CartPole up
for 500 steps or swing Acrobot up), the twin replays the same actions from the
same seed, and every step must agree bit for bit.
"""

import math

import gymnasium as gym
import numpy as np
import pytest
from episodes import Episode
from episodes import play_gym as play
from morphoplast.envs import (
    TASKS,
    VARIANTS,
    PhysicsSwitch,
    Rollout,
    env_observe,
    env_reward,
    env_step,
    initial_states,
    make_env,
    params_for,
    physics_phase,
    rollout_actions,
    task_spec,
    variant_params,
)
from morphoplast.envs._libm import libm_cos, libm_pow, libm_sin
from morphoplast.envs.twins import AC_LINK_MASS_2, CP_MASSPOLE, CP_POLEMASS_LENGTH, CP_TOTAL_MASS
from numba import njit

# --- policies: (float32 observation, 0-based step, rng) -> action -------------


def _random(n_actions):
    return lambda obs, t, rng: int(rng.integers(n_actions))


def _constant(action):
    return lambda obs, t, rng: action


def _alternating(a, b, period):
    return lambda obs, t, rng: a if (t // period) % 2 == 0 else b


def _cartpole_pd(obs, t, rng):
    """Balances CartPole for the full 500 steps, also under the physics variants."""
    x, x_dot, theta, theta_dot = obs.astype(np.float64)
    return int(theta + 0.5 * theta_dot + 0.05 * x + 0.2 * x_dot > 0.0)


def _noisy(policy, eps):
    return lambda obs, t, rng: int(rng.integers(2)) if rng.random() < eps else policy(obs, t, rng)


def _pd_then_push():
    """PD control until a random onset in [150, 500), then push right until the pole falls:
    episodes that end at many different steps after a switch."""
    onset = [0]

    def policy(obs, t, rng):
        if t == 0:
            onset[0] = int(rng.integers(150, 500))
        return 1 if t >= onset[0] else _cartpole_pd(obs, t, rng)

    return policy


def _acrobot_pump(obs, t, rng):
    """Torque against the first joint's velocity: reaches the goal in ~70-140 steps."""
    return 0 if obs[4] > 0 else 2


def _acrobot_mix(obs, t, rng):
    """A weaker swing-up: reaches the goal in ~100-320 steps."""
    return 2 if obs[4] + 0.3 * obs[5] > 0 else 0


POLICIES = {
    "cartpole": {
        "random": _random(2),
        "const0": _constant(0),
        "const1": _constant(1),
        "alternating": _alternating(0, 1, 1),
        "pd": _cartpole_pd,
        "pd_noisy": _noisy(_cartpole_pd, 0.3),
        "pd_then_push": _pd_then_push(),
    },
    "acrobot": {
        "random": _random(3),
        "const0": _constant(0),
        "const2": _constant(2),
        "alternating": _alternating(0, 2, 7),
        "pump": _acrobot_pump,
        "mix_noisy": lambda obs, t, rng: (
            int(rng.integers(3)) if rng.random() < 0.1 else _acrobot_mix(obs, t, rng)
        ),
    },
}

# --- side-by-side driver ------------------------------------------------------


def play_gym(task, seed, policy, variant=None, switch_step=None) -> Episode:
    """One episode of the real gymnasium env; ``policy(obs, t, rng)`` with an rng seeded
    from the episode's seed."""
    rng = np.random.default_rng(seed + 7919)
    return play(task, seed, lambda obs, t: policy(obs, t, rng), variant, switch_step)


def replay_twin(task, seeds, episodes, variant=None, switch_step=None) -> tuple[Rollout, int]:
    """The twin on the same seeds and actions (padded with 0 after each episode's end)."""
    params1, params2, step = variant_params(task, variant, switch_step)
    actions = np.zeros((len(episodes), max(len(e.actions) for e in episodes)), dtype=np.int64)
    for b, episode in enumerate(episodes):
        actions[b, : len(episode.actions)] = episode.actions
    return rollout_actions(task, seeds, actions, params1, params2, step), step


def assert_identical(episode: Episode, rollout: Rollout, b: int, label: str) -> None:
    n = len(episode.actions)
    assert rollout.lengths[b] == n, f"{label}: episode length"
    twin_obs = rollout.observations[b, : n + 1]
    mismatch = np.nonzero((twin_obs.view(np.uint32) != episode.observations.view(np.uint32)).any(1))
    assert mismatch[0].size == 0, f"{label}: observations differ from step {mismatch[0][:1]}"
    assert np.array_equal(rollout.rewards[b, :n], episode.rewards), f"{label}: rewards"
    assert np.array_equal(rollout.terminated[b, :n], episode.terminated), f"{label}: terminated"
    assert np.array_equal(rollout.truncated[b, :n], episode.truncated), f"{label}: truncated"


# (task, variant, switch_step or None for the variant's default, first seed, number of seeds)
CONFIGS = [
    ("cartpole", None, None, 0, 40),
    ("cartpole", "gravity_2x", None, 1000, 30),
    ("cartpole", "heavy_pole", None, 2000, 30),
    ("cartpole", "heavy_pole", 9, 3000, 30),  # early switch: short episodes cross it too
    ("cartpole", {"force_mag": 20.0}, 40, 4000, 30),
    ("cartpole", {"length": 0.8, "tau": 0.01, "masscart": 2.0}, 1, 5000, 25),
    ("cartpole", {"theta_threshold_radians": 0.1, "x_threshold": 1.0}, 150, 6000, 25),
    ("acrobot", None, None, 0, 25),
    ("acrobot", "link2_mass_2x", None, 1000, 20),
    ("acrobot", {"LINK_LENGTH_1": 1.2}, 20, 2000, 15),
    ("acrobot", {"dt": 0.1, "LINK_MOI": 1.5, "LINK_MASS_1": 0.7}, 100, 3000, 15),
    ("acrobot", {"MAX_VEL_1": 2.0, "LINK_COM_POS_2": 0.6, "LINK_COM_POS_1": 0.4}, 5, 4000, 15),
]


@pytest.mark.parametrize(("task", "variant", "switch_step", "first_seed", "n_seeds"), CONFIGS)
def test_twin_matches_gymnasium(task, variant, switch_step, first_seed, n_seeds):
    seeds = list(range(first_seed, first_seed + n_seeds))
    episodes, labels, episode_seeds = [], [], []
    for seed in seeds:
        for name, policy in POLICIES[task].items():
            episodes.append(play_gym(task, seed, policy, variant, switch_step))
            labels.append(f"{task} {variant} seed={seed} policy={name}")
            episode_seeds.append(seed)
    rollout, step = replay_twin(task, episode_seeds, episodes, variant, switch_step)
    for b, (episode, label) in enumerate(zip(episodes, labels, strict=True)):
        assert_identical(episode, rollout, b, label)
        expected_phases = [physics_phase(t, step) for t in range(1, len(episode.actions) + 1)]
        assert episode.phases.tolist() == expected_phases, f"{label}: phases"

    # The comparison covered what it should: full-length and failed episodes,
    # and (with a variant) episodes that ran on after the switch.
    lengths = rollout.lengths
    assert (lengths == TASKS[task].max_steps).any()
    assert rollout.terminated.any()
    if variant is not None:
        assert (lengths > step).sum() >= n_seeds // 2
        ended_after = rollout.terminated[:, step - 1 :].any()
        assert ended_after or task == "acrobot" and step >= 100


def test_terminal_step_at_the_time_limit():
    """CartPole terminating on step 500 exactly: terminated and truncated both True, reward 1."""
    found = 0
    for seed in range(200, 230):
        balanced = play_gym("cartpole", seed, _cartpole_pd)
        prefix = balanced.actions[:500]
        # Balance, then push one way until the pole falls; find the push onset that
        # makes it fall on the last step (cheaply, with the twin).
        onsets = np.arange(440, 500)
        candidates = np.array([np.r_[prefix[:k], np.ones(500 - k, np.int64)] for k in onsets])
        rollout = rollout_actions("cartpole", [seed] * len(onsets), candidates)
        hits = np.nonzero((rollout.lengths == 500) & rollout.terminated[:, -1])[0]
        if hits.size == 0:
            continue
        actions = candidates[hits[0]]
        episode = play_gym("cartpole", seed, lambda obs, t, rng, a=actions: int(a[t]))
        assert episode.terminated[-1] and episode.truncated[-1] and episode.rewards[-1] == 1.0
        twin = rollout_actions("cartpole", [seed], actions[None])
        assert_identical(episode, twin, 0, f"seed={seed}")
        found += 1
        if found == 3:
            break
    assert found >= 1


# --- initial states and parameters ---------------------------------------------


@pytest.mark.parametrize("task", ["acrobot", "cartpole"])
def test_initial_states_match_reset(task):
    seeds = [*range(300), 42_000_000, 2**31 - 1, 2**40 + 3]
    states, observations = initial_states(task, np.array(seeds))
    assert states.dtype == np.float64 and observations.dtype == np.float32
    env = gym.make(TASKS[task].gym_id)
    for i, seed in enumerate(seeds):
        obs, _ = env.reset(seed=seed)
        assert np.array_equal(observations[i].view(np.uint32), obs.view(np.uint32))
        assert np.array_equal(states[i], np.asarray(env.unwrapped.state, dtype=np.float64))


@pytest.mark.parametrize("task", sorted(TASKS))
def test_task_spec_matches_gymnasium(task):
    spec = TASKS[task]
    if spec.extra:
        pytest.importorskip("Box2D", reason=f"needs morphoplast[{spec.extra}]")
    env = gym.make(spec.gym_id)
    assert env.spec.max_episode_steps == spec.max_steps
    if task in ("cartpole", "acrobot"):
        assert spec.max_steps == 500
    assert env.observation_space.shape == (spec.obs_dim,)
    if spec.continuous:
        assert env.action_space.shape == (spec.n_actions,)
        assert env.action_space.low.tolist() == list(spec.action_low)
        assert env.action_space.high.tolist() == list(spec.action_high)
    else:
        assert env.action_space.n == spec.n_actions
    assert spec.min_neurons == spec.obs_dim + spec.n_actions


def test_params_follow_the_wrapper_registry():
    default = params_for("cartpole")
    heavy = params_for("cartpole", VARIANTS["cartpole"]["heavy_pole"].changes)
    assert default[CP_MASSPOLE] == 0.1 and heavy[CP_MASSPOLE] == 1.0
    assert heavy[CP_TOTAL_MASS] == 1.0 + 1.0 and heavy[CP_POLEMASS_LENGTH] == 1.0 * 0.5
    assert default[CP_TOTAL_MASS] == 0.1 + 1.0 and default[CP_POLEMASS_LENGTH] == 0.1 * 0.5
    p1, p2, step = variant_params("acrobot", "link2_mass_2x")
    assert (p1[AC_LINK_MASS_2], p2[AC_LINK_MASS_2], step) == (1.0, 2.0, 50)
    p1, p2, step = variant_params("cartpole")
    assert np.array_equal(p1, p2) and step == 501
    assert variant_params("cartpole", "gravity_2x", 123)[2] == 123
    with pytest.raises(ValueError, match="gravty"):
        params_for("cartpole", {"gravty": 20.0})


# --- the maths library ------------------------------------------------------------


@njit(cache=True)
def _libm_values(xs, out):
    for i in range(xs.size):
        out[i, 0] = libm_cos(xs[i])
        out[i, 1] = libm_sin(xs[i])
        out[i, 2] = libm_pow(xs[i], 2.0)
        out[i, 3] = math.cos(xs[i])
        out[i, 4] = math.sin(xs[i])


def test_compiled_trig_and_pow_match_numpy():
    """The twins' cos/sin/pow, and numba's math.cos/sin, equal NumPy's float64 scalar ops."""
    rng = np.random.default_rng(3)
    xs = np.concatenate([rng.uniform(-s, s, 20_000) for s in (0.3, 3.2, 10.0, 40.0)])
    out = np.empty((xs.size, 5))
    _libm_values(xs, out)
    scalar = np.array([(np.cos(x), np.sin(x), x**2) for x in xs])  # what gymnasium calls
    assert np.array_equal(out[:, 0], scalar[:, 0]) and np.array_equal(out[:, 3], scalar[:, 0])
    assert np.array_equal(out[:, 1], scalar[:, 1]) and np.array_equal(out[:, 4], scalar[:, 1])
    assert np.array_equal(out[:, 2], scalar[:, 2])  # not always x * x (glibc pow misrounds)
    assert np.array_equal(out[:, 0], np.cos(xs)) and np.array_equal(out[:, 1], np.sin(xs))


# --- the kernels inside another numba kernel (how the evaluator uses them) ----------


@njit(cache=True)
def _closed_loop_pd(code, state, first_obs, params1, params2, switch_step, max_steps, obs_out):
    """CartPole under the PD controller, entirely in numba; returns (length, return)."""
    obs = first_obs.copy()
    total = 0.0
    for t in range(max_steps):
        u = np.float64(obs[2]) + 0.5 * np.float64(obs[3]) + 0.05 * np.float64(obs[0])
        action = 1 if u + 0.2 * np.float64(obs[1]) > 0.0 else 0
        step = t + 1
        params = params2 if physics_phase(step, switch_step) == 2 else params1
        terminated = env_step(code, state, action, params)
        env_observe(code, state, obs)
        obs_out[step] = obs
        total += env_reward(code, terminated)
        if terminated:
            return step, total
    return max_steps, total


def test_kernels_compose_inside_numba():
    spec = task_spec("cartpole")
    params1, params2, step = variant_params("cartpole", {"theta_threshold_radians": 0.03}, 60)
    lengths = set()
    for seed in range(40, 60):
        states, first = initial_states("cartpole", [seed])
        obs = np.zeros((spec.max_steps + 1, spec.obs_dim), dtype=np.float32)
        obs[0] = first[0]
        length, total = _closed_loop_pd(
            spec.code, states[0], first[0], params1, params2, step, spec.max_steps, obs
        )
        episode = play_gym("cartpole", seed, _cartpole_pd, {"theta_threshold_radians": 0.03}, 60)
        assert length == len(episode.actions) and total == episode.rewards.sum()
        assert np.array_equal(
            obs[: length + 1].view(np.uint32), episode.observations.view(np.uint32)
        )
        lengths.add(length)
    assert len(lengths) > 1


# --- rollout_actions API ----------------------------------------------------------


def test_rollout_actions_shapes_and_validation():
    rollout = rollout_actions("acrobot", [1, 2, 3], np.ones(20, dtype=np.int64))  # broadcast
    assert rollout.observations.shape == (3, 21, 6) and rollout.rewards.shape == (3, 20)
    assert rollout.lengths.tolist() == [20, 20, 20] and not rollout.truncated.any()
    assert (rollout.rewards == -1.0).all()
    with pytest.raises(ValueError, match="actions"):
        rollout_actions("cartpole", [1], np.array([[0, 2]]))
    with pytest.raises(ValueError, match="B=2"):
        rollout_actions("cartpole", [1, 2], np.zeros((3, 5), dtype=np.int64))
    with pytest.raises(ValueError, match="switch_step"):
        rollout_actions("cartpole", [1], np.zeros((1, 5), dtype=np.int64), switch_step=0)
    with pytest.raises(ValueError, match="unknown task"):
        rollout_actions("pong", [1], np.zeros((1, 5), dtype=np.int64))


# --- the PhysicsSwitch wrapper ------------------------------------------------------


def test_physics_switch_phases_and_reset():
    env = make_env("cartpole", "heavy_pole", switch_step=5)
    physics = env.unwrapped
    assert isinstance(env, PhysicsSwitch) and env.spec.max_episode_steps == 500
    for _ in range(2):  # the second episode starts from restored defaults
        _, info = env.reset(seed=0)
        assert info["phase"] == 1
        assert (physics.masspole, physics.total_mass, physics.polemass_length) == (0.1, 1.1, 0.05)
        for step in range(1, 9):
            _, _, terminated, _, info = env.step(step % 2)
            assert info["phase"] == (2 if step >= 5 else 1)
            expected = (1.0, 2.0, 0.5) if step >= 5 else (0.1, 1.1, 0.05)
            assert (physics.masspole, physics.total_mass, physics.polemass_length) == expected
            assert not terminated
    env.reset()
    assert (physics.masspole, physics.total_mass, physics.polemass_length) == (0.1, 1.1, 0.05)


def test_physics_switch_from_the_first_step_and_on_acrobot():
    env = make_env("acrobot", "link2_mass_2x", switch_step=1)
    env.reset(seed=3)
    assert env.unwrapped.LINK_MASS_2 == 1.0
    assert env.step(1)[4]["phase"] == 2
    assert env.unwrapped.LINK_MASS_2 == 2.0 and "LINK_MASS_2" in vars(env.unwrapped)
    assert type(env.unwrapped).LINK_MASS_2 == 1.0  # set on the instance, class untouched
    env.reset()
    assert env.unwrapped.LINK_MASS_2 == 1.0
    assert make_env("acrobot", "link2_mass_2x").switch_step == 50
    assert make_env("Acrobot-v1", {"dt": 0.1}).switch_step == 50  # gym id alias, task default


def test_variant_registry_is_the_spec():
    assert dict(VARIANTS["cartpole"]["gravity_2x"].changes) == {"gravity": 20.0}
    assert dict(VARIANTS["cartpole"]["heavy_pole"].changes) == {"masspole": 1.0}
    assert dict(VARIANTS["acrobot"]["link2_mass_2x"].changes) == {"LINK_MASS_2": 2.0}
    assert VARIANTS["cartpole"]["gravity_2x"].switch_step == 200
    assert VARIANTS["cartpole"]["heavy_pole"].switch_step == 200
    assert VARIANTS["acrobot"]["link2_mass_2x"].switch_step == 50
    assert make_env("cartpole").spec.max_episode_steps == 500
    assert not isinstance(make_env("cartpole", None, 100), PhysicsSwitch)


@pytest.mark.parametrize(
    ("task", "variant", "switch_step", "expected"),
    [
        ("cartpole", "gravity_3x", None, r"unknown variant 'gravity_3x'.*gravity_2x.*heavy_pole"),
        ("acrobot", "heavy_pole", None, r"unknown variant 'heavy_pole'.*link2_mass_2x"),
        ("cartpole", {"gravty": 20.0}, None, r"\['gravty'\].*valid attributes.*'gravity'"),
        ("cartpole", {"total_mass": 2.0}, None, r"total_mass is derived"),
        ("acrobot", {"LINK_MASS_3": 2.0}, None, r"LINK_MASS_3.*'LINK_MASS_2'"),
        ("cartpole", {"gravity": "strong"}, None, r"'gravity' needs a number"),
        ("cartpole", "heavy_pole", 0, r"switch_step must be an int >= 1"),
        ("cartpole", "heavy_pole", 2.5, r"switch_step must be an int >= 1"),
        ("FrozenLake-v1", "heavy_pole", None, r"named variants exist only for tasks"),
        ("FrozenLake-v1", {"nrow": 5}, None, r"needs an explicit switch_step"),
        (
            "mountaincar",
            "heavy_pole",
            None,
            r"unknown variant 'heavy_pole' for task 'mountaincar' \('heavy_pole' is a variant "
            r"of task 'cartpole'\).*force_half.*gravity_1_5x",
        ),
        (
            "pendulum",
            "gravity_1_5x",
            0,
            r"switch_step must be an int >= 1",
        ),
        ("lunarlander", "mass_2x", None, r"variant of task 'pendulum'.*valid variants: \[\]"),
        ("cartpole", 3, None, r"variant must be a name or a dict"),
    ],
)
def test_bad_variants_raise_one_clear_error(task, variant, switch_step, expected):
    with pytest.raises(ValueError, match=expected):
        make_env(task, variant, switch_step)


def test_any_gymnasium_id_and_attribute():
    env = make_env("MountainCar-v0", {"force": 0.002}, switch_step=3)
    env.reset(seed=0)
    for _ in range(3):
        env.step(1)
    assert env.unwrapped.force == 0.002
    env.reset()
    assert env.unwrapped.force == 0.001
    with pytest.raises(ValueError, match="valid attributes.*'force'"):
        make_env("MountainCar-v0", {"forc": 0.002}, switch_step=3)
    plain = make_env("MountainCar-v0")
    assert not isinstance(plain, PhysicsSwitch) and plain.spec.id == "MountainCar-v0"


def test_strata():
    cartpole, acrobot = TASKS["cartpole"], TASKS["acrobot"]
    assert [cartpole.stratum(r) for r in (0, 199.9, 200, 349, 350, 450, 474.9, 475, 500)] == [
        "weak", "weak", "low_mid", "low_mid", "high_mid", "near_perfect", "near_perfect",
        "perfect", "perfect",
    ]  # fmt: skip
    assert [acrobot.stratum(r) for r in (-500, -450, -300.5, -300, -200, -100, -60)] == [
        "weak", "low_mid", "low_mid", "high_mid", "near_perfect", "perfect", "perfect",
    ]  # fmt: skip
    assert (cartpole.min_neurons, acrobot.min_neurons) == (6, 9)
