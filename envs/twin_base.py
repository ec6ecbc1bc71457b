"""The plug-in point of the numba twins: what a twin module provides, and how compiled
kernels reach it without knowing any task.

A twin module (``twins.py`` for CartPole and Acrobot, ``twin_mountaincar.py``, ...)
builds one :class:`Twin` and registers it.  Its ``tag`` is an instance of a NamedTuple
class of its own; kernels take the tag as an argument (``TaskSpec.code``) and call

    env_step(code, state, action, params) -> terminated
    env_act(code, state, outs, act, low, high, params) -> terminated   # readout + step
    env_observe(code, state, out)
    env_reward(code, terminated, state)

which numba resolves at compile time, from the tag's type, to the twin's own njit
functions.  A kernel is therefore compiled once per task and cached on disk like any
other (a NamedTuple type pickles by its class's name, unlike a function argument), and
adding a task edits no kernel.

Twin functions (njit; ``state`` is the twin's float64 state vector, updated in place,
``params`` a float64 vector from ``Twin.params``):

    step(state, action, params) -> terminated    # action: int64, or float32[k] for a Box
    observe(state, out_f32)
    reward(state, terminated) -> float64         # the reward of the step just taken
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._jit import lazy_module, overload

types = lazy_module("numba.core.types")
errors = lazy_module("numba.core.errors")


@dataclass(frozen=True)
class Twin:
    """What one twin module gives the rest of the project.

    ``reset(seed) -> (state float64[state_size], obs float32[obs_dim])`` is
    ``env.reset(seed=seed)``; ``params(unwrapped_env) -> float64[P]`` packs the physics
    of an env instance; ``physics`` (a ``physics.PhysicsModel``) says which attributes of
    ``env_class`` may change.  ``continuous``: the action is a float32 vector (Box).
    """

    tag: Any
    env_class: type
    physics: Any
    state_size: int
    step: Callable
    observe: Callable
    reward: Callable
    reset: Callable[[int], tuple[np.ndarray, np.ndarray]]
    params: Callable[[Any], np.ndarray]
    continuous: bool = False


_TWINS: dict[type, Twin] = {}


def register_twin(twin: Twin) -> Twin:
    """Make ``twin`` reachable from kernels through its tag's type."""
    _TWINS[type(twin.tag)] = twin
    return twin


def registered_twins() -> tuple[Twin, ...]:
    return tuple(_TWINS.values())


def _twin_of(code) -> Twin:
    """The twin of a tag's numba type (or of a tag value, outside numba)."""
    cls = getattr(code, "instance_class", None) or type(code)
    twin = _TWINS.get(cls)
    if twin is None:
        raise errors.TypingError(
            f"{code} is not the code of a registered twin (TaskSpec.code of a task with a twin)"
        )
    return twin


_NO_STATE = np.zeros(1)


# Outside numba these are plain Python calls; inside numba the overloads below inline
# the twin's own function.


def env_step(code, state, action, params):
    """The twin's ``step``: ``state`` in place, returns ``terminated``."""
    return _twin_of(code).step(state, action, params)


def env_observe(code, state, out):
    """The twin's observation of ``state`` into the float32 ``out``."""
    _twin_of(code).observe(state, out)


def env_reward(code, terminated, state=None):
    """The reward of the step just taken (``state`` may be left out for tasks whose reward
    depends only on ``terminated``: CartPole, Acrobot, MountainCar)."""
    return _twin_of(code).reward(_NO_STATE if state is None else state, terminated)


def env_act(code, state, outs, act, low, high, params):
    """The action read off the output states ``outs`` (float32), then ``step``.

    Discrete: the first argmax of ``outs``.  Box (EXTENSIONS.md E1): ``act[i] =
    float32(low[i] + (float64(outs[i]) + 1) / 2 * (high[i] - low[i]))``, computed in
    float64 from the float32 state; ``act`` (float32) is what the env receives.
    """
    twin = _twin_of(code)
    if twin.continuous:
        for i in range(act.size):
            act[i] = np.float32(low[i] + (np.float64(outs[i]) + 1.0) / 2.0 * (high[i] - low[i]))
        return twin.step(state, act, params)
    return twin.step(state, first_argmax(outs), params)


def first_argmax(values) -> int:
    """Index of the largest value; the first one on ties."""
    best = 0
    for k in range(1, values.size):
        if values[k] > values[best]:
            best = k
    return best


def _absent(arg) -> bool:
    return arg is None or isinstance(arg, types.Omitted | types.NoneType)


@overload(env_step)
def _env_step(code, state, action, params):
    step = _twin_of(code).step

    def impl(code, state, action, params):
        return step(state, action, params)

    return impl


@overload(env_observe)
def _env_observe(code, state, out):
    observe = _twin_of(code).observe

    def impl(code, state, out):
        observe(state, out)

    return impl


@overload(env_reward)
def _env_reward(code, terminated, state=None):
    reward = _twin_of(code).reward
    if _absent(state):
        no_state = _NO_STATE

        def impl_no_state(code, terminated, state=None):
            return reward(no_state, terminated)

        return impl_no_state

    def impl(code, terminated, state=None):
        return reward(state, terminated)

    return impl


@overload(env_act)
def _env_act(code, state, outs, act, low, high, params):
    twin = _twin_of(code)
    step = twin.step
    if twin.continuous:

        def impl_box(code, state, outs, act, low, high, params):
            for i in range(act.size):
                act[i] = np.float32(low[i] + (np.float64(outs[i]) + 1.0) / 2.0 * (high[i] - low[i]))
            return step(state, act, params)

        return impl_box

    def impl_discrete(code, state, outs, act, low, high, params):
        best = 0
        for k in range(1, outs.size):
            if outs[k] > outs[best]:
                best = k
        return step(state, best, params)

    return impl_discrete
