"""Numba twin of gymnasium's MountainCarContinuous-v0, bit-exact to the installed source.

``Continuous_MountainCarEnv`` mixes precisions, and the twin follows every cast:

- ``reset`` stores a float64 state; every ``step`` stores ``np.array([position,
  velocity], dtype=np.float32)``, so step 1 computes in float64 and later steps with
  ``np.float32`` scalars;
- under NumPy 2's promotion rules (NEP 50) an ``np.float32`` combined with a Python
  float stays float32 (the Python float is rounded to float32 first), comparisons
  included; an ``np.float32`` with an ``np.float64`` is float64;
- ``force = min(max(action[0], min_action), max_action)`` keeps the float32 action
  unless it lies outside the bounds, when it becomes the Python float bound;
- the speed and position limits replace a value by a Python float, the left-wall
  stop by the int 0.

Each intermediate therefore carries a kind (float64 / float32 / Python float) and the
twin applies the rule of each operation.  The reward (``100`` on reaching the goal,
minus ``pow(action, 2) * 0.1``, from the unclipped action) is left in the state vector.

State vector: [position, velocity, reward of the last step, 1.0 once the state is float32].
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from gymnasium.envs.classic_control import utils as cc_utils
from gymnasium.envs.classic_control.continuous_mountain_car import Continuous_MountainCarEnv
from gymnasium.utils import seeding

from .._jit import njit
from ._libm import libm_cos, libm_pow
from .physics import PhysicsModel
from .twin_base import Twin, register_twin

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}
F32 = np.float32

MCC_MIN_ACTION = 0
MCC_MAX_ACTION = 1
MCC_MIN_POSITION = 2
MCC_MAX_POSITION = 3
MCC_MAX_SPEED = 4
MCC_GOAL_POSITION = 5
MCC_GOAL_VELOCITY = 6
MCC_POWER = 7
_ATTRIBUTES = (
    "min_action",
    "max_action",
    "min_position",
    "max_position",
    "max_speed",
    "goal_position",
    "goal_velocity",
    "power",
)
MOUNTAINCAR_CONTINUOUS_PHYSICS = PhysicsModel(adjustable=_ATTRIBUTES)

_GRAVITY = 0.0025  # a literal in ``step``, not an attribute

# kinds of an intermediate value
_F64 = 0  # np.float64
_F32 = 1  # np.float32
_PY = 2  # a Python float (or int)


def _params(env) -> np.ndarray:
    return np.array([float(getattr(env, a)) for a in _ATTRIBUTES], dtype=np.float64)


@njit(**_JIT)
def _gt(x, kind, bound):
    """``x > bound`` for a value of ``kind`` and a Python-float bound."""
    if kind == _F32:
        return F32(x) > F32(bound)
    return x > bound


@njit(**_JIT)
def _lt(x, kind, bound):
    if kind == _F32:
        return F32(x) < F32(bound)
    return x < bound


@njit(**_JIT)
def _ge(x, kind, bound):
    if kind == _F32:
        return F32(x) >= F32(bound)
    return x >= bound


@njit(**_JIT)
def _eq(x, kind, bound):
    if kind == _F32:
        return F32(x) == F32(bound)
    return x == bound


@njit(**_JIT)
def mountaincar_continuous_step(state, action, p):
    """``Continuous_MountainCarEnv.step`` on ``state`` in place; returns ``terminated``.

    ``action``: the float32 action vector the env receives.
    """
    kind = _F32 if state[3] != 0.0 else _F64  # of position and velocity as read
    position = state[0]
    velocity = state[1]
    a = action[0]

    # force = min(max(a, min_action), max_action): Python keeps the first argument
    # unless the other compares strictly greater (max) / smaller (min).
    force = np.float64(a)
    force_kind = _F32
    if _lt(force, force_kind, p[MCC_MIN_ACTION]):
        force = p[MCC_MIN_ACTION]
        force_kind = _PY
    if _gt(force, force_kind, p[MCC_MAX_ACTION]):
        force = p[MCC_MAX_ACTION]
        force_kind = _PY

    # velocity += force * self.power - 0.0025 * math.cos(3 * position)
    if kind == _F32:
        c = libm_cos(np.float64(F32(3.0) * F32(position)))
    else:
        c = libm_cos(3 * position)
    g = _GRAVITY * c  # Python float
    if force_kind == _F32:
        d = np.float64(F32(F32(force) * F32(p[MCC_POWER])) - F32(g))
    else:
        d = force * p[MCC_POWER] - g
    if kind == _F32:  # np.float32 + (np.float32 or a Python float): float32
        velocity = np.float64(F32(velocity) + F32(d))
        v_kind = _F32
    else:  # np.float64 + (np.float32 or a Python float): float64
        velocity = velocity + d
        v_kind = _F64

    max_speed = p[MCC_MAX_SPEED]
    if _gt(velocity, v_kind, max_speed):
        velocity = max_speed
        v_kind = _PY
    if _lt(velocity, v_kind, -max_speed):
        velocity = -max_speed
        v_kind = _PY

    # position += velocity
    if kind == _F32:
        position = np.float64(F32(position) + F32(velocity))
        p_kind = _F32
    else:
        position = position + velocity
        p_kind = _F64
    if _gt(position, p_kind, p[MCC_MAX_POSITION]):
        position = p[MCC_MAX_POSITION]
        p_kind = _PY
    if _lt(position, p_kind, p[MCC_MIN_POSITION]):
        position = p[MCC_MIN_POSITION]
        p_kind = _PY
    if _eq(position, p_kind, p[MCC_MIN_POSITION]) and _lt(velocity, v_kind, 0.0):
        velocity = 0.0
        v_kind = _PY

    terminated = _ge(position, p_kind, p[MCC_GOAL_POSITION]) and _ge(
        velocity, v_kind, p[MCC_GOAL_VELOCITY]
    )
    reward = 100.0 if terminated else 0.0
    reward = reward - libm_pow(np.float64(a), 2.0) * 0.1

    state[0] = np.float64(F32(position))
    state[1] = np.float64(F32(velocity))
    state[2] = reward
    state[3] = 1.0
    return terminated


@njit(**_JIT)
def mountaincar_continuous_observe(state, out):
    out[0] = F32(state[0])
    out[1] = F32(state[1])


@njit(**_JIT)
def mountaincar_continuous_reward(state, terminated):
    return state[2]


def _reset(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``Continuous_MountainCarEnv.reset(seed=seed)``: state vector and observation."""
    rng, _ = seeding.np_random(seed)
    low, high = cc_utils.maybe_parse_reset_bounds(None, -0.6, -0.4)
    state = np.array([rng.uniform(low=low, high=high), 0])
    return np.array([state[0], state[1], 0.0, 0.0]), np.array(state, dtype=np.float32)


class MountainCarContinuousTag(NamedTuple):
    """Kernels' handle on the MountainCarContinuous twin (``TaskSpec.code``)."""

    code: int = 3


TWIN = register_twin(
    Twin(
        tag=MountainCarContinuousTag(),
        env_class=Continuous_MountainCarEnv,
        physics=MOUNTAINCAR_CONTINUOUS_PHYSICS,
        state_size=4,
        step=mountaincar_continuous_step,
        observe=mountaincar_continuous_observe,
        reward=mountaincar_continuous_reward,
        reset=_reset,
        params=_params,
        continuous=True,
    )
)
