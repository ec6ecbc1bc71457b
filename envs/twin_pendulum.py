"""Numba twin of gymnasium's Pendulum-v1, bit-exact to the installed source.

``PendulumEnv`` keeps a float64 state; the torque ``u`` is the float32 action, so
(NumPy 2, NEP 50) ``np.clip(u, -max_torque, max_torque)`` clips in float32,
``u ** 2`` is C ``powf``, and ``0.001 * u**2`` and ``3.0 / (m * l**2) * u`` are float32
products (the Python float rounded to float32 first), which then join float64 sums.
``angle_normalize`` is NumPy's float64 ``%`` (fmod, then the sign fix-up of
``npy_divmod``); ``x ** 2`` of a float64 is C ``pow``.  Constant sub-expressions
(``3 * g / (2 * l)``, ``3.0 / (m * l**2)``) are computed in Python, as gymnasium does.

State vector: [theta, theta_dot, reward of the last step].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from gymnasium.envs.classic_control.pendulum import DEFAULT_X, DEFAULT_Y, PendulumEnv
from gymnasium.utils import seeding

from .._jit import njit
from ._libm import libm_cos, libm_pow, libm_powf, libm_sin
from .physics import PhysicsModel
from .twin_base import Twin, register_twin

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}
F32 = np.float32

PD_MAX_SPEED = 0
PD_MAX_TORQUE = 1
PD_DT = 2
PD_G = 3
PD_M = 4
PD_L = 5
PD_GRAVITY_TERM = 6  # 3 * g / (2 * l)
PD_TORQUE_TERM = 7  # 3.0 / (m * l**2)
PD_N_PARAMS = 8

PENDULUM_PHYSICS = PhysicsModel(adjustable=("max_speed", "max_torque", "dt", "g", "m", "l"))

_PI = np.pi
_TWO_PI = 2 * np.pi


def _params(env) -> np.ndarray:
    g, m, l = env.g, env.m, env.l  # noqa: E741
    params = np.empty(PD_N_PARAMS, dtype=np.float64)
    params[PD_MAX_SPEED] = env.max_speed
    params[PD_MAX_TORQUE] = env.max_torque
    params[PD_DT] = env.dt
    params[PD_G] = g
    params[PD_M] = m
    params[PD_L] = l
    params[PD_GRAVITY_TERM] = 3 * g / (2 * l)
    params[PD_TORQUE_TERM] = 3.0 / (m * l**2)
    return params


@njit(**_JIT)
def _remainder(a, b):
    """NumPy's float64 ``a % b`` (``npy_divmod``'s modulus)."""
    mod = np.fmod(a, b)  # exact, whatever the implementation
    if b == 0.0:
        return mod
    if mod != 0.0:
        if (b < 0.0) != (mod < 0.0):
            mod = mod + b
    else:
        mod = math.copysign(0.0, b)
    return mod


@njit(**_JIT)
def _clip(x, lo, hi):
    """``np.clip`` of a scalar: ``min(max(x, lo), hi)`` as NumPy's ``_NPY_CLIP``."""
    y = x if x > lo else lo
    return y if y < hi else hi


@njit(**_JIT)
def pendulum_step(state, action, p):
    """``PendulumEnv.step`` on ``state`` in place (never terminates); the reward goes to
    ``state[2]``.  ``action``: the float32 action vector the env receives."""
    th = state[0]
    thdot = state[1]
    max_torque = F32(p[PD_MAX_TORQUE])
    u = _clip(action[0], -max_torque, max_torque)  # float32
    an = _remainder(th + _PI, _TWO_PI) - _PI
    costs = (
        libm_pow(an, 2.0)
        + 0.1 * libm_pow(thdot, 2.0)
        + np.float64(F32(0.001) * libm_powf(u, F32(2.0)))
    )
    newthdot = (
        thdot
        + (p[PD_GRAVITY_TERM] * libm_sin(th) + np.float64(F32(p[PD_TORQUE_TERM]) * u)) * p[PD_DT]
    )
    newthdot = _clip(newthdot, -p[PD_MAX_SPEED], p[PD_MAX_SPEED])
    newth = th + newthdot * p[PD_DT]
    state[0] = newth
    state[1] = newthdot
    state[2] = -costs
    return False


@njit(**_JIT)
def pendulum_observe(state, out):
    """``_get_obs``: [cos(theta), sin(theta), theta_dot] as float32."""
    out[0] = F32(libm_cos(state[0]))
    out[1] = F32(libm_sin(state[0]))
    out[2] = F32(state[1])


@njit(**_JIT)
def pendulum_reward(state, terminated):
    return state[2]


def _reset(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``PendulumEnv.reset(seed=seed)``: state vector and observation."""
    rng, _ = seeding.np_random(seed)
    high = np.array([DEFAULT_X, DEFAULT_Y])
    low = -high
    state = rng.uniform(low=low, high=high)
    theta, thetadot = state
    obs = np.array([np.cos(theta), np.sin(theta), thetadot], dtype=np.float32)
    return np.array([state[0], state[1], 0.0]), obs


class PendulumTag(NamedTuple):
    """Kernels' handle on the Pendulum twin (``TaskSpec.code``)."""

    code: int = 4


TWIN = register_twin(
    Twin(
        tag=PendulumTag(),
        env_class=PendulumEnv,
        physics=PENDULUM_PHYSICS,
        state_size=3,
        step=pendulum_step,
        observe=pendulum_observe,
        reward=pendulum_reward,
        reset=_reset,
        params=_params,
        continuous=True,
    )
)
