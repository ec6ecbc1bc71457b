"""The slow path: the reference's episode step by step on a real gymnasium environment.

This is the reference's computation written out (spec sections 3-5): the rules' NumPy
versions, and the controller's ``tanh(W @ x)`` through the one-vector compiled form
(``controller_of``). That form equals the NumPy model of the reference's BLAS
(``matvec_tanh_numpy``) on every CPU (tests/test_controller.py); the model itself is too
slow for whole episodes. It is the oracle the batched compiled rollout and the twins are
tested against, and it runs any gymnasium task with a
Box or Discrete observation space and a Discrete or Box action space (EXTENSIONS.md E1:
a Box of dimension k reads k outputs, ``action_i = low_i + (x_i + 1) / 2 * (high_i -
low_i)`` in float64 from the float32 state, passed as a float32 array; Discrete: the
first argmax). It is also the evaluator of tasks without a numba twin (LunarLander).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ..development.network import Network
from ..plasticity.rules import OFF_ON, get_rule
from .controller import matvec_tanh_raw, prepare_matvec
from .rollout import DW1, DW2, LENGTH, N_STATS, PHASE1, PHASE1_LENGTH, TOTAL


def observation_encoder(space: gym.Space):
    """Observation -> float32 vector: Box flattened, Discrete one-hot."""
    if isinstance(space, gym.spaces.Box):
        return lambda obs: np.asarray(obs, dtype=np.float32).ravel()
    if isinstance(space, gym.spaces.Discrete):

        def one_hot(obs):
            v = np.zeros(space.n, dtype=np.float32)
            v[int(obs) - space.start] = 1.0
            return v

        return one_hot
    raise ValueError(f"observation space {space} is not Box or Discrete")


def action_decoder(space: gym.Space):
    """Output states (float32) -> the env's action: Discrete the first argmax (an int),
    Box the E1 readout (a float32 array of the space's shape)."""
    if isinstance(space, gym.spaces.Discrete):
        start = int(space.start)
        return lambda out: start + int(np.argmax(out))
    if isinstance(space, gym.spaces.Box):
        low = np.asarray(space.low, dtype=np.float64).ravel()
        high = np.asarray(space.high, dtype=np.float64).ravel()
        if not (np.isfinite(low).all() and np.isfinite(high).all()):
            raise ValueError(f"action space {space} is unbounded; the readout needs bounds")
        shape = space.shape

        def readout(out):
            value = low + (out.astype(np.float64) + 1.0) / 2.0 * (high - low)
            return value.astype(np.float32).reshape(shape)

        return readout
    raise ValueError(f"action space {space} is not Box or Discrete")


def _action_size(space: gym.Space) -> int:
    if isinstance(space, gym.spaces.Discrete):
        return int(space.n)
    if isinstance(space, gym.spaces.Box):
        return int(np.prod(space.shape))
    raise ValueError(f"action space {space} is not Box or Discrete")


def task_dims(env: gym.Env) -> tuple[int, int]:
    """(input_dim, number of outputs) of a gymnasium env the controller can drive."""
    n_out = _action_size(env.action_space)
    space = env.observation_space
    if isinstance(space, gym.spaces.Box):
        return int(np.prod(space.shape)), n_out
    if isinstance(space, gym.spaces.Discrete):
        return int(space.n), n_out
    raise ValueError(f"observation space {space} is not Box or Discrete")


def controller_of(net: Network):
    """(edge_order, think): ``think(w[edge_order], x)`` is tanh(W @ x) of ``net`` with
    weights w (caller order), as the reference computes it."""
    plan = prepare_matvec(net.n_neurons, net.post, net.pre)

    def think(w_plan: np.ndarray, x: np.ndarray) -> np.ndarray:
        y = np.empty_like(x)
        matvec_tanh_raw(plan.code, plan.work, w_plan, x, y)
        return y

    return plan.edge_order, think


def _add_step(out: np.ndarray, reward: float, t: int, in_phase2: bool) -> None:
    """Step t's reward into an episode's statistics (``out``, the rollout's layout)."""
    out[TOTAL] += reward
    out[LENGTH] = t
    if not in_phase2:
        out[PHASE1] += reward
        out[PHASE1_LENGTH] = t


def rollout_gym(
    net: Network,
    env: gym.Env,
    eta: float,
    decay: float,
    protocol: int,
    seed: int,
    rule: str = "hebbian_decay",
) -> np.ndarray:
    """One episode from ``env.reset(seed=seed)``; returns the per-episode statistics vector
    (same layout as the compiled rollout's ``stats[point, episode]``)."""
    update = get_rule(rule).numpy
    encode = observation_encoder(env.observation_space)
    decode = action_decoder(env.action_space)
    n, n_edges = net.n_neurons, net.n_edges
    edge_order, think = controller_of(net)
    w0 = net.weight.astype(np.float32)
    w = w0.copy()
    p = np.zeros(n_edges, dtype=np.float32)
    x = np.zeros(n, dtype=np.float32)
    plastic = eta != 0.0
    out = np.zeros(N_STATS)
    obs, _ = env.reset(seed=seed)
    t = 0
    while True:
        t += 1
        x[net.inputs] = encode(obs)
        w_plan = w[edge_order]
        h = np.zeros(n_edges, dtype=np.float32)
        for _ in range(net.thinking_steps):
            y = think(w_plan, x)
            h += y[net.post] * x[net.pre]
            x = y
        action = decode(x[net.outputs])
        obs, reward, terminated, truncated, info = env.step(action)
        in_phase2 = info.get("phase", 1) == 2
        _add_step(out, reward, t, in_phase2)
        if plastic and n_edges and (in_phase2 or protocol != OFF_ON):
            p_new = update(p, h, w0, eta, decay)
            delta = p_new - p
            w = w + delta
            p = p_new
            out[DW2 if in_phase2 else DW1] += float(np.abs(delta).astype(np.float64).mean())
        if terminated or truncated:
            return out


def evaluate_on_env(
    net: Network, env: gym.Env, points, seeds, rule: str = "hebbian_decay"
) -> np.ndarray:
    """Any gymnasium task: ``stats[point, episode]`` of ``net`` on ``env`` (e.g.
    ``make_env("MountainCar-v0", {"force": 0.002}, switch_step=100)``) for a
    :class:`~.evaluator.Points` batch. Build the network for ``task_dims(env)``."""
    obs_dim, n_actions = task_dims(env)
    if net.inputs.size != obs_dim or net.outputs.size != n_actions:
        raise ValueError(
            f"the network has {net.inputs.size} inputs / {net.outputs.size} "
            f"outputs; the task needs {obs_dim} / {n_actions}"
        )
    stats = np.zeros((len(points), len(seeds), N_STATS))
    for i in range(len(points)):
        for s, seed in enumerate(seeds):
            stats[i, s] = rollout_gym(
                net,
                env,
                float(points.eta[i]),
                float(points.decay[i]),
                int(points.protocol[i]),
                int(seed),
                rule,
            )
    return stats


def rollout_gym_general(
    net: Network,
    env: gym.Env,
    rule,
    eta: float,
    decay: float,
    protocol: int,
    theta: np.ndarray,
    seed: int,
    plastic: bool = True,
    tags: np.ndarray | None = None,
) -> np.ndarray:
    """``rollout_gym`` for a rule with named parameters (``plasticity.rules`` general
    signature, its NumPy version): theta the point's parameters in the rule's order
    (w_max included), tags per edge the dominant morphogen of its source."""
    from .evaluator import modulatory_neuron

    names = list(rule.params)
    w_max = float(theta[names.index("w_max")])
    beta = None if rule.reward_beta is None else float(theta[names.index(rule.reward_beta)])
    mod = modulatory_neuron(net)
    encode = observation_encoder(env.observation_space)
    decode = action_decoder(env.action_space)
    n, n_edges = net.n_neurons, net.n_edges
    T = net.thinking_steps
    tags = np.zeros(n_edges, dtype=np.int64) if tags is None else np.asarray(tags, np.int64)
    edge_order, think = controller_of(net)
    w0 = net.weight.astype(np.float32)
    w = w0.copy()
    p = np.zeros(n_edges, dtype=np.float32)
    elig = np.zeros(n_edges, dtype=np.float32)
    x = np.zeros(n, dtype=np.float32)
    rbar = 0.0
    trace = plastic and n_edges > 0
    out = np.zeros(N_STATS)
    obs, _ = env.reset(seed=seed)
    t = 0
    while True:
        t += 1
        x[net.inputs] = encode(obs)
        w_plan = w[edge_order]
        h = np.zeros(n_edges, dtype=np.float32)
        sa = np.zeros(n, dtype=np.float32)
        sb = np.zeros(n, dtype=np.float32)
        sq = np.zeros(n, dtype=np.float32)
        for _ in range(T):
            y = think(w_plan, x)
            h += y[net.post] * x[net.pre]
            sa += x
            sb += y
            sq += y * y
            x = y
        action = decode(x[net.outputs])
        obs, reward, terminated, truncated, info = env.step(action)
        in_phase2 = info.get("phase", 1) == 2
        _add_step(out, reward, t, in_phase2)
        if trace:
            mr = float(reward) - rbar
            mn = float(x[mod]) if mod >= 0 else 1.0
            p_new, elig = rule.numpy(
                p, elig, h, sa[net.pre], sb[net.post], sq[net.post], w, w0, T, eta, decay,
                theta, tags, mr, mn,
            )  # fmt: skip
            if np.isfinite(w_max):
                c = np.float32(w_max)
                wc = w0 + p_new
                p_new = np.where(wc > c, c - w0, np.where(wc < -c, -c - w0, p_new))
                p_new = p_new.astype(np.float32)
            if in_phase2 or protocol != OFF_ON:
                delta = p_new - p
                w = w + delta
                p = p_new
                out[DW2 if in_phase2 else DW1] += float(np.abs(delta).astype(np.float64).mean())
            if beta is not None:
                rbar = rbar + beta * (float(reward) - rbar)
        if terminated or truncated:
            return out
