"""Environments: the real gymnasium tasks with mid-episode physics switches, and
bit-exact numba twins of them for fast batched evaluation."""

from .physics import (
    VARIANTS,
    PhysicsModel,
    PhysicsSwitch,
    Variant,
    apply_changes,
    make_env,
    physics_model,
    resolve_variant,
)
from .tasks import STRATA, TASKS, FitnessScale, TaskSpec, load_tasks, task_spec, twin_tasks
from .twin_base import Twin, env_act, register_twin
from .twins import (
    Rollout,
    acrobot_observe,
    acrobot_step,
    cartpole_observe,
    cartpole_step,
    env_observe,
    env_reward,
    env_step,
    initial_states,
    params_for,
    physics_phase,
    rollout_actions,
    variant_params,
)

__all__ = [
    "STRATA",
    "TASKS",
    "VARIANTS",
    "PhysicsModel",
    "PhysicsSwitch",
    "Rollout",
    "FitnessScale",
    "TaskSpec",
    "Twin",
    "Variant",
    "acrobot_observe",
    "acrobot_step",
    "apply_changes",
    "cartpole_observe",
    "cartpole_step",
    "env_act",
    "env_observe",
    "env_reward",
    "env_step",
    "initial_states",
    "load_tasks",
    "make_env",
    "params_for",
    "physics_model",
    "physics_phase",
    "register_twin",
    "resolve_variant",
    "rollout_actions",
    "task_spec",
    "twin_tasks",
    "variant_params",
]
