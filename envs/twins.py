"""Numba twins of gymnasium's CartPole-v1 and Acrobot-v1, bit-exact to the installed source.

Bit-exact means: from the same reset seed and the same actions, the twin gives
the same float32 observations, rewards, terminated and truncated flags as
``gym.make("CartPole-v1")`` / ``gym.make("Acrobot-v1")``, at every step, with
or without a mid-episode physics switch.  That holds because

- initial states are drawn by gymnasium's own ``seeding.np_random`` and reset
  observations computed with NumPy exactly as ``reset`` does (``initial_states``);
- the step kernels evaluate gymnasium's float64 formulas in the same order
  (numba keeps Python's evaluation order; no fastmath, so no reassociation or
  FMA contraction), with libm ``cos``/``sin``/``pow`` (see ``_libm``);
- sub-expressions made only of physics constants (``m1 * lc1**2``, ...) are
  computed in Python by the same expressions and stored in the parameter
  vector, so the Python-float ``pow`` gymnasium uses for them is used too.

Kernels (njit, callable from other numba code; ``state`` is float64[4], updated
in place, ``params`` a float64 vector from ``params_for``):

    cartpole_step(state, action, params) -> terminated
    cartpole_observe(state, out_f32)
    acrobot_step(state, action, params) -> terminated
    acrobot_observe(state, out_f32)          # not for the reset state, see below
    physics_phase(step, switch_step) -> 1 or 2

Both are registered as ``twin_base.Twin``s, so kernels reach them (and every other
task's twin) through ``env_step(code, ...)``, ``env_observe(code, ...)`` and
``env_reward(code, terminated, state)`` with ``code = TaskSpec.code``.  The Python side
(``initial_states``, ``params_for``, ``variant_params``, ``rollout_actions``) serves
every registered twin.

The phase-2 vector is used from the 1-based ``switch_step``-th step on, as the
``PhysicsSwitch`` wrapper does.  Truncation is the caller's: TimeLimit sets it
when the step count reaches ``TaskSpec.max_steps`` (also on a terminal step).
"""

import functools
from typing import NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control import utils as cc_utils
from gymnasium.envs.classic_control.acrobot import AcrobotEnv
from gymnasium.envs.classic_control.cartpole import CartPoleEnv
from gymnasium.utils import seeding

from .._jit import njit
from ._libm import libm_cos, libm_pow, libm_sin
from .physics import (
    ACROBOT_PHYSICS,
    CARTPOLE_PHYSICS,
    apply_changes,
    check_switch_step,
    resolve_variant,
)
from .tasks import task_spec
from .twin_base import Twin, env_observe, env_reward, env_step, register_twin

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

# --- CartPole ---------------------------------------------------------------

# Layout of a CartPole parameter vector: CartPoleEnv attributes.
CP_GRAVITY = 0
CP_MASSCART = 1
CP_MASSPOLE = 2
CP_TOTAL_MASS = 3
CP_LENGTH = 4
CP_POLEMASS_LENGTH = 5
CP_FORCE_MAG = 6
CP_TAU = 7
CP_THETA_THRESHOLD = 8
CP_X_THRESHOLD = 9
CP_N_PARAMS = 10


def _cartpole_params(env) -> np.ndarray:
    """The parameter vector of an unwrapped CartPoleEnv."""
    if env.kinematics_integrator != "euler" or env._sutton_barto_reward:
        raise ValueError("the CartPole twin implements the euler integrator and +1 rewards only")
    return np.array(
        [
            env.gravity,
            env.masscart,
            env.masspole,
            env.total_mass,
            env.length,
            env.polemass_length,
            env.force_mag,
            env.tau,
            env.theta_threshold_radians,
            env.x_threshold,
        ],
        dtype=np.float64,
    )


@njit(**_JIT)
def cartpole_step(state, action, params):
    """``CartPoleEnv.step`` on ``state`` in place; returns ``terminated``."""
    x = state[0]
    x_dot = state[1]
    theta = state[2]
    theta_dot = state[3]
    force = params[CP_FORCE_MAG] if action == 1 else -params[CP_FORCE_MAG]
    costheta = libm_cos(theta)
    sintheta = libm_sin(theta)
    total_mass = params[CP_TOTAL_MASS]
    polemass_length = params[CP_POLEMASS_LENGTH]
    # np.square(v) is v * v.
    temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass
    thetaacc = (params[CP_GRAVITY] * sintheta - costheta * temp) / (
        params[CP_LENGTH] * (4.0 / 3.0 - params[CP_MASSPOLE] * (costheta * costheta) / total_mass)
    )
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    # kinematics_integrator == "euler": every update uses the old values.
    tau = params[CP_TAU]
    x = x + tau * x_dot
    x_dot = x_dot + tau * xacc
    theta = theta + tau * theta_dot
    theta_dot = theta_dot + tau * thetaacc
    state[0] = x
    state[1] = x_dot
    state[2] = theta
    state[3] = theta_dot
    x_threshold = params[CP_X_THRESHOLD]
    theta_threshold = params[CP_THETA_THRESHOLD]
    return (
        x < -x_threshold or x > x_threshold or theta < -theta_threshold or theta > theta_threshold
    )


@njit(**_JIT)
def cartpole_observe(state, out):
    """The observation ``np.array(state, dtype=np.float32)`` into ``out``."""
    for i in range(4):
        out[i] = np.float32(state[i])


# --- Acrobot ----------------------------------------------------------------

# Layout of an Acrobot parameter vector: AcrobotEnv attributes, then the
# constant sub-expressions of ``_dsdt`` and ``rk4``, computed in Python by
# ``_acrobot_params`` with gymnasium's own expressions.
AC_DT = 0
AC_LINK_LENGTH_1 = 1
AC_LINK_LENGTH_2 = 2
AC_LINK_MASS_1 = 3
AC_LINK_MASS_2 = 4
AC_LINK_COM_POS_1 = 5
AC_LINK_COM_POS_2 = 6
AC_LINK_MOI = 7
AC_MAX_VEL_1 = 8
AC_MAX_VEL_2 = 9
AC_HALF_DT = 10  # rk4: dt2 = dt / 2.0
AC_SIXTH_DT = 11  # rk4: dt / 6.0
AC_D1_A = 12  # m1 * lc1**2
AC_D1_B = 13  # l1**2 + lc2**2
AC_D1_C = 14  # 2 * l1 * lc2
AC_D2_A = 15  # lc2**2
AC_D2_B = 16  # l1 * lc2
AC_PHI2 = 17  # m2 * lc2 * g
AC_PHI1_A = 18  # -m2 * l1 * lc2
AC_PHI1_B = 19  # 2 * m2 * l1 * lc2
AC_PHI1_C = 20  # (m1 * lc1 + m2 * l1) * g
AC_DD2_A = 21  # m2 * l1 * lc2
AC_DD2_DEN = 22  # m2 * lc2**2 + I2
AC_N_PARAMS = 23

_ACROBOT_G = 9.8  # a local constant of AcrobotEnv._dsdt, not an attribute
_PI = np.pi
_HALF_PI = _PI / 2.0  # `pi / 2.0` and `pi / 2` in _dsdt: the same double
_TWO_PI = _PI - (-_PI)  # wrap(x, -pi, pi): diff = M - m


def _acrobot_params(env) -> np.ndarray:
    """The parameter vector of an unwrapped AcrobotEnv (``_dsdt``'s constants in its order)."""
    if env.book_or_nips != "book" or env.torque_noise_max > 0 or env.AVAIL_TORQUE != [-1.0, 0.0, 1]:
        raise ValueError("the Acrobot twin implements the noiseless 'book' dynamics only")
    m1, m2 = env.LINK_MASS_1, env.LINK_MASS_2
    l1 = env.LINK_LENGTH_1
    lc1, lc2 = env.LINK_COM_POS_1, env.LINK_COM_POS_2
    I2 = env.LINK_MOI
    g = _ACROBOT_G
    t = [0, env.dt]  # rk4(self._dsdt, s_augmented, [0, self.dt])
    dt = t[1] - t[0]
    values = {
        AC_DT: env.dt,
        AC_LINK_LENGTH_1: l1,
        AC_LINK_LENGTH_2: env.LINK_LENGTH_2,
        AC_LINK_MASS_1: m1,
        AC_LINK_MASS_2: m2,
        AC_LINK_COM_POS_1: lc1,
        AC_LINK_COM_POS_2: lc2,
        AC_LINK_MOI: I2,
        AC_MAX_VEL_1: env.MAX_VEL_1,
        AC_MAX_VEL_2: env.MAX_VEL_2,
        AC_HALF_DT: dt / 2.0,
        AC_SIXTH_DT: dt / 6.0,
        AC_D1_A: m1 * lc1**2,
        AC_D1_B: l1**2 + lc2**2,
        AC_D1_C: 2 * l1 * lc2,
        AC_D2_A: lc2**2,
        AC_D2_B: l1 * lc2,
        AC_PHI2: m2 * lc2 * g,
        AC_PHI1_A: -m2 * l1 * lc2,
        AC_PHI1_B: 2 * m2 * l1 * lc2,
        AC_PHI1_C: (m1 * lc1 + m2 * l1) * g,
        AC_DD2_A: m2 * l1 * lc2,
        AC_DD2_DEN: m2 * lc2**2 + I2,
    }
    params = np.empty(AC_N_PARAMS, dtype=np.float64)
    for index, value in values.items():
        params[index] = value
    return params


@njit(**_JIT)
def _acrobot_dsdt(theta1, theta2, dtheta1, dtheta2, a, p):
    """``AcrobotEnv._dsdt`` ("book" dynamics) without the constant 5th component."""
    m2 = p[AC_LINK_MASS_2]
    moi = p[AC_LINK_MOI]  # I1 and I2
    cos_theta2 = libm_cos(theta2)
    sin_theta2 = libm_sin(theta2)
    d1 = p[AC_D1_A] + m2 * (p[AC_D1_B] + p[AC_D1_C] * cos_theta2) + moi + moi
    d2 = m2 * (p[AC_D2_A] + p[AC_D2_B] * cos_theta2) + moi
    phi2 = p[AC_PHI2] * libm_cos(theta1 + theta2 - _HALF_PI)
    phi1 = (
        p[AC_PHI1_A] * libm_pow(dtheta2, 2.0) * sin_theta2
        - p[AC_PHI1_B] * dtheta2 * dtheta1 * sin_theta2
        + p[AC_PHI1_C] * libm_cos(theta1 - _HALF_PI)
        + phi2
    )
    ddtheta2 = (a + d2 / d1 * phi1 - p[AC_DD2_A] * libm_pow(dtheta1, 2.0) * sin_theta2 - phi2) / (
        p[AC_DD2_DEN] - libm_pow(d2, 2.0) / d1
    )
    ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
    return dtheta1, dtheta2, ddtheta1, ddtheta2


@njit(**_JIT)
def _wrap(x, m, M, diff):
    """acrobot.wrap (diff = M - m)."""
    while x > M:
        x = x - diff
    while x < m:
        x = x + diff
    return x


@njit(**_JIT)
def _bound(x, m, M):
    """acrobot.bound: Python's ``min(max(x, m), M)`` (keeps the first argument on ties)."""
    y = m if m > x else x
    return M if M < y else y


@njit(**_JIT)
def acrobot_step(state, action, params):
    """``AcrobotEnv.step`` on ``state`` in place; returns ``terminated``.

    ``rk4`` integrates the augmented state (s, torque) over [0, dt]; the torque's
    derivative is 0.0, so its component stays exactly the torque in every stage
    and is passed as a scalar here.  ``yout[1] = y0 + dt / 6.0 * (k1 + 2 * k2 +
    2 * k3 + k4)`` is evaluated left to right.
    """
    torque = action - 1.0  # AVAIL_TORQUE = [-1.0, 0.0, +1]
    s0 = state[0]
    s1 = state[1]
    s2 = state[2]
    s3 = state[3]
    h = params[AC_HALF_DT]
    dt = params[AC_DT]  # rk4's dt = t[1] - t[0] = self.dt - 0, the same double
    a0, a1, a2, a3 = _acrobot_dsdt(s0, s1, s2, s3, torque, params)
    b0, b1, b2, b3 = _acrobot_dsdt(
        s0 + h * a0, s1 + h * a1, s2 + h * a2, s3 + h * a3, torque, params
    )
    c0, c1, c2, c3 = _acrobot_dsdt(
        s0 + h * b0, s1 + h * b1, s2 + h * b2, s3 + h * b3, torque, params
    )
    d0, d1, d2, d3 = _acrobot_dsdt(
        s0 + dt * c0, s1 + dt * c1, s2 + dt * c2, s3 + dt * c3, torque, params
    )
    sixth = params[AC_SIXTH_DT]
    n0 = s0 + sixth * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
    n1 = s1 + sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
    n2 = s2 + sixth * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
    n3 = s3 + sixth * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
    n0 = _wrap(n0, -_PI, _PI, _TWO_PI)
    n1 = _wrap(n1, -_PI, _PI, _TWO_PI)
    n2 = _bound(n2, -params[AC_MAX_VEL_1], params[AC_MAX_VEL_1])
    n3 = _bound(n3, -params[AC_MAX_VEL_2], params[AC_MAX_VEL_2])
    state[0] = n0
    state[1] = n1
    state[2] = n2
    state[3] = n3
    # _terminal: -cos(s[0]) - cos(s[1] + s[0]) > 1.0
    return -libm_cos(n0) - libm_cos(n1 + n0) > 1.0


@njit(**_JIT)
def acrobot_observe(state, out):
    """``_get_ob`` of a stepped (float64) state into ``out``.

    Not for the reset state: gymnasium keeps that in float32 and takes float32
    cos/sin of it; use the first observation from ``initial_states``.
    """
    out[0] = np.float32(libm_cos(state[0]))
    out[1] = np.float32(libm_sin(state[0]))
    out[2] = np.float32(libm_cos(state[1]))
    out[3] = np.float32(libm_sin(state[1]))
    out[4] = np.float32(state[2])
    out[5] = np.float32(state[3])


# --- registration ---------------------------------------------------------------


@njit(**_JIT)
def cartpole_reward(state, terminated):
    """1.0 on every step, the terminal one included."""
    return 1.0


@njit(**_JIT)
def acrobot_reward(state, terminated):
    """-1.0, 0.0 when terminal."""
    return 0.0 if terminated else -1.0


@njit(**_JIT)
def physics_phase(step, switch_step):
    """Phase of the 1-based ``step``: 2 from ``switch_step`` on (``PhysicsSwitch``'s rule)."""
    return 2 if step >= switch_step else 1


# --- Python side: parameters and initial states ------------------------------


def params_for(task: str, changes=None) -> np.ndarray:
    """The float64 parameter vector of ``task`` with physics ``changes`` applied.

    The changes go through ``physics.apply_changes`` on a fresh instance of the
    gymnasium env, so defaults, valid names and derived quantities are exactly
    those of the installed gymnasium and of the ``PhysicsSwitch`` wrapper.
    """
    key = tuple(sorted((changes or {}).items()))
    try:
        return _cached_params(task_spec(task).name, key).copy()
    except TypeError:  # an unhashable value: let apply_changes name what is wrong
        return _fresh_params(task, key)


def _fresh_params(task: str, changes: tuple) -> np.ndarray:
    spec = task_spec(task)
    twin = spec.twin_impl
    env = gym.make(spec.gym_id).unwrapped
    if changes:
        apply_changes(env, dict(changes))
    return twin.params(env)


# gym.make costs milliseconds; a campaign or sweep asks for the same few vectors
# thousands of times
_cached_params = functools.lru_cache(maxsize=256)(_fresh_params)


def variant_params(task: str, variant=None, switch_step: int | None = None):
    """``(params1, params2, switch_step)`` for the twin, resolved like ``physics.make_env``.

    Without a variant both vectors are the defaults and ``switch_step`` is
    ``max_steps + 1``, so phase 2 never starts.
    """
    spec = task_spec(task)
    params1 = params_for(task)
    resolved = resolve_variant(task, variant, switch_step)
    if resolved is None:
        return params1, params1.copy(), spec.max_steps + 1
    changes, step = resolved
    return params1, params_for(task, changes), step


def _cartpole_reset(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``CartPoleEnv.reset(seed=seed)``: state and observation."""
    rng, _ = seeding.np_random(seed)
    low, high = cc_utils.maybe_parse_reset_bounds(None, -0.05, 0.05)
    state = rng.uniform(low=low, high=high, size=(4,))
    return state, np.array(state, dtype=np.float32)


def _acrobot_reset(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``AcrobotEnv.reset(seed=seed)``: the float32 state (as float64, exactly what the
    first step's ``np.append(s, torque)`` promotes it to) and ``_get_ob`` of the
    float32 state, whose cos/sin NumPy computes in float32."""
    rng, _ = seeding.np_random(seed)
    low, high = cc_utils.maybe_parse_reset_bounds(None, -0.1, 0.1)
    s = rng.uniform(low=low, high=high, size=(4,)).astype(np.float32)
    obs = np.array(
        [np.cos(s[0]), np.sin(s[0]), np.cos(s[1]), np.sin(s[1]), s[2], s[3]], dtype=np.float32
    )
    return s.astype(np.float64), obs


class CartPoleTag(NamedTuple):
    """Kernels' handle on the CartPole twin (``TaskSpec.code``)."""

    code: int = 0


class AcrobotTag(NamedTuple):
    """Kernels' handle on the Acrobot twin (``TaskSpec.code``)."""

    code: int = 1


CARTPOLE_TWIN = register_twin(
    Twin(
        tag=CartPoleTag(),
        env_class=CartPoleEnv,
        physics=CARTPOLE_PHYSICS,
        state_size=4,
        step=cartpole_step,
        observe=cartpole_observe,
        reward=cartpole_reward,
        reset=_cartpole_reset,
        params=_cartpole_params,
    )
)
ACROBOT_TWIN = register_twin(
    Twin(
        tag=AcrobotTag(),
        env_class=AcrobotEnv,
        physics=ACROBOT_PHYSICS,
        state_size=4,
        step=acrobot_step,
        observe=acrobot_observe,
        reward=acrobot_reward,
        reset=_acrobot_reset,
        params=_acrobot_params,
    )
)


def twin_for(task: str) -> Twin:
    """The registered twin of a task with one (imports its module)."""
    return task_spec(task).twin_impl


def initial_states(task: str, seeds) -> tuple[np.ndarray, np.ndarray]:
    """Float64 (B, state_size) states and float32 (B, obs_dim) observations after
    ``reset(seed=s)``."""
    spec = task_spec(task)
    twin = spec.twin_impl
    seeds = [int(s) for s in np.atleast_1d(np.asarray(seeds))]
    states = np.empty((len(seeds), twin.state_size), dtype=np.float64)
    obs = np.empty((len(seeds), spec.obs_dim), dtype=np.float32)
    for i, seed in enumerate(seeds):
        states[i], obs[i] = twin.reset(seed)
    return states, obs


# --- batched rollouts of fixed action sequences ------------------------------


class Rollout(NamedTuple):
    """Per-step results of ``rollout_actions`` for B episodes of up to T steps.

    ``observations[:, 0]`` is the reset observation and ``observations[:, t]`` the
    one returned by step t; entries after an episode's end are zero/False.
    """

    observations: np.ndarray  # float32 (B, T + 1, obs_dim)
    rewards: np.ndarray  # float64 (B, T)
    terminated: np.ndarray  # bool (B, T)
    truncated: np.ndarray  # bool (B, T)
    lengths: np.ndarray  # int64 (B,): steps taken


@njit(**_JIT)
def _rollout_kernel(
    code, states, first_obs, actions, params1, params2, switch_step, max_steps,
    observations, rewards, terminated, truncated, lengths,
):  # fmt: skip
    n_episodes = actions.shape[0]
    n_steps = actions.shape[1]
    for b in range(n_episodes):
        state = states[b].copy()
        observations[b, 0] = first_obs[b]
        for t in range(n_steps):
            step = t + 1
            params = params2[b] if physics_phase(step, switch_step) == 2 else params1[b]
            term = env_step(code, state, actions[b, t], params)
            env_observe(code, state, observations[b, step])
            rewards[b, t] = env_reward(code, term, state)
            terminated[b, t] = term
            truncated[b, t] = step >= max_steps  # TimeLimit
            lengths[b] = step
            if term or step >= max_steps:
                break


def _per_episode(params, n_episodes: int) -> np.ndarray:
    """A parameter vector, or one per episode, as a contiguous (B, P) float64 array."""
    params = np.atleast_2d(np.asarray(params, dtype=np.float64))
    return np.ascontiguousarray(np.broadcast_to(params, (n_episodes, params.shape[1])))


def rollout_actions(
    task: str,
    seeds,
    action_sequences,
    params1: np.ndarray | None = None,
    params2: np.ndarray | None = None,
    switch_step: int | None = None,
) -> Rollout:
    """Run the twin from ``reset(seed=s)`` for each seed, taking the actions given.

    ``action_sequences`` is (B, T) (or (T,) for all seeds) integers for a Discrete task,
    (B, T, k) (or (T, k)) float32 actions for a Box task, passed to the twin as they are
    (gymnasium clips them itself); an episode stops at termination, at truncation
    (``max_steps``) or after T actions.  ``params1`` /
    ``params2`` are a vector or one per episode (B, P); ``params2`` applies from
    the 1-based ``switch_step`` on.  Defaults: no physics change.
    """
    spec = task_spec(task)
    states, first_obs = initial_states(task, seeds)
    n_episodes = len(states)
    actions = np.asarray(action_sequences)
    per_step = (spec.n_actions,) if spec.continuous else ()
    if actions.ndim == 1 + len(per_step):
        actions = np.broadcast_to(actions, (n_episodes, *actions.shape))
    if actions.ndim != 2 + len(per_step) or actions.shape[0] != n_episodes:
        shape = ", ".join(["T", *map(str, per_step)])
        raise ValueError(f"action_sequences must be (B={n_episodes}, {shape}), got {actions.shape}")
    if spec.continuous:
        if actions.shape[2] != spec.n_actions or not np.issubdtype(actions.dtype, np.floating):
            raise ValueError(f"actions must be float32 vectors of size {spec.n_actions}")
        actions = np.ascontiguousarray(actions, dtype=np.float32)
    else:
        if not np.issubdtype(actions.dtype, np.integer) or (
            actions.size and (actions.min() < 0 or actions.max() >= spec.n_actions)
        ):
            raise ValueError(f"actions must be integers in [0, {spec.n_actions})")
        actions = np.ascontiguousarray(actions, dtype=np.int64)
    if params1 is None:
        params1 = params_for(task)
    if params2 is None:
        params2 = params1
    if switch_step is None:
        switch_step = spec.max_steps + 1
    switch_step = check_switch_step(switch_step)
    per_episode = [_per_episode(p, n_episodes) for p in (params1, params2)]
    n_steps = actions.shape[1]
    observations = np.zeros((n_episodes, n_steps + 1, spec.obs_dim), dtype=np.float32)
    rewards = np.zeros((n_episodes, n_steps), dtype=np.float64)
    terminated = np.zeros((n_episodes, n_steps), dtype=np.bool_)
    truncated = np.zeros((n_episodes, n_steps), dtype=np.bool_)
    lengths = np.zeros(n_episodes, dtype=np.int64)
    _rollout_kernel(
        spec.code, states, first_obs, actions, per_episode[0], per_episode[1],
        switch_step, spec.max_steps, observations, rewards, terminated, truncated, lengths,
    )  # fmt: skip
    return Rollout(observations, rewards, terminated, truncated, lengths)
