"""Numba twin of gymnasium's MountainCar-v0, bit-exact to the installed source.

``MountainCarEnv`` keeps its state as float64 (a NumPy array after ``reset``, then a
tuple of ``np.float64`` / a plain ``0`` after the left-wall stop): every step is float64
arithmetic, ``math.cos`` is libm ``cos``, ``np.clip`` of a scalar keeps the value or
takes the bound.  The observation is the float32 cast of the state; the reward -1.0.

State vector: [position, velocity].  Parameters: the env attributes below.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from gymnasium.envs.classic_control import utils as cc_utils
from gymnasium.envs.classic_control.mountain_car import MountainCarEnv
from gymnasium.utils import seeding

from .._jit import njit
from ._libm import libm_cos
from .physics import PhysicsModel
from .twin_base import Twin, register_twin

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

MC_FORCE = 0
MC_GRAVITY = 1
MC_MAX_SPEED = 2
MC_MIN_POSITION = 3
MC_MAX_POSITION = 4
MC_GOAL_POSITION = 5
MC_GOAL_VELOCITY = 6
_ATTRIBUTES = (
    "force",
    "gravity",
    "max_speed",
    "min_position",
    "max_position",
    "goal_position",
    "goal_velocity",
)

# ``low`` / ``high`` (the observation bounds) are built from these in ``__init__`` but
# only the observation space uses them.
MOUNTAINCAR_PHYSICS = PhysicsModel(adjustable=_ATTRIBUTES)


def _params(env) -> np.ndarray:
    return np.array([float(getattr(env, a)) for a in _ATTRIBUTES], dtype=np.float64)


@njit(**_JIT)
def _clip(x, lo, hi):
    """``np.clip`` of a float64 scalar: ``min(max(x, lo), hi)`` as NumPy's ``_NPY_CLIP``."""
    y = x if x > lo else lo
    return y if y < hi else hi


@njit(**_JIT)
def mountaincar_step(state, action, p):
    """``MountainCarEnv.step`` on ``state`` in place; returns ``terminated``."""
    position = state[0]
    velocity = state[1]
    velocity = velocity + ((action - 1) * p[MC_FORCE] + libm_cos(3 * position) * (-p[MC_GRAVITY]))
    velocity = _clip(velocity, -p[MC_MAX_SPEED], p[MC_MAX_SPEED])
    position = position + velocity
    position = _clip(position, p[MC_MIN_POSITION], p[MC_MAX_POSITION])
    if position == p[MC_MIN_POSITION] and velocity < 0:
        velocity = 0.0
    state[0] = position
    state[1] = velocity
    return position >= p[MC_GOAL_POSITION] and velocity >= p[MC_GOAL_VELOCITY]


@njit(**_JIT)
def mountaincar_observe(state, out):
    out[0] = np.float32(state[0])
    out[1] = np.float32(state[1])


@njit(**_JIT)
def mountaincar_reward(state, terminated):
    return -1.0


def _reset(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``MountainCarEnv.reset(seed=seed)``: state and observation."""
    rng, _ = seeding.np_random(seed)
    low, high = cc_utils.maybe_parse_reset_bounds(None, -0.6, -0.4)
    state = np.array([rng.uniform(low=low, high=high), 0])
    return state.astype(np.float64), np.array(state, dtype=np.float32)


class MountainCarTag(NamedTuple):
    """Kernels' handle on the MountainCar twin (``TaskSpec.code``)."""

    code: int = 2


TWIN = register_twin(
    Twin(
        tag=MountainCarTag(),
        env_class=MountainCarEnv,
        physics=MOUNTAINCAR_PHYSICS,
        state_size=2,
        step=mountaincar_step,
        observe=mountaincar_observe,
        reward=mountaincar_reward,
        reset=_reset,
        params=_params,
    )
)
