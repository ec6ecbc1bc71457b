"""Environments: the real gymnasium tasks with mid-episode physics switches, and
bit-exact numba twins of them for fast batched evaluation.

The names below are imported from their modules on first use (PEP 562): a command that
needs only the task table (``develop``: a task's input and output sizes) imports neither
gymnasium nor numba.
"""

from __future__ import annotations

import importlib
from typing import Any

_MODULE_OF = {
    "VARIANTS": "physics",
    "PhysicsModel": "physics",
    "PhysicsSwitch": "physics",
    "Variant": "physics",
    "apply_changes": "physics",
    "make_env": "physics",
    "physics_model": "physics",
    "resolve_variant": "physics",
    "STRATA": "tasks",
    "TASKS": "tasks",
    "FitnessScale": "tasks",
    "TaskSpec": "tasks",
    "load_tasks": "tasks",
    "task_spec": "tasks",
    "twin_tasks": "tasks",
    "Twin": "twin_base",
    "env_act": "twin_base",
    "register_twin": "twin_base",
    "Rollout": "twins",
    "acrobot_observe": "twins",
    "acrobot_step": "twins",
    "cartpole_observe": "twins",
    "cartpole_step": "twins",
    "env_observe": "twins",
    "env_reward": "twins",
    "env_step": "twins",
    "initial_states": "twins",
    "params_for": "twins",
    "physics_phase": "twins",
    "rollout_actions": "twins",
    "variant_params": "twins",
}

__all__ = sorted(_MODULE_OF)


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # found directly from now on
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_MODULE_OF))
