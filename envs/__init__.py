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
from .tasks import STRATA, TASKS, TaskSpec, task_spec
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
    "TaskSpec",
    "Variant",
    "acrobot_observe",
    "acrobot_step",
    "apply_changes",
    "cartpole_observe",
    "cartpole_step",
    "env_observe",
    "env_reward",
    "env_step",
    "initial_states",
    "make_env",
    "params_for",
    "physics_model",
    "physics_phase",
    "resolve_variant",
    "rollout_actions",
    "task_spec",
    "variant_params",
]
