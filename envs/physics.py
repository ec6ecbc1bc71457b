"""Mid-episode physics changes for the non-stationary experiments (spec §5).

One source of truth for what may change and how: ``PhysicsModel`` says which
attributes of an unwrapped gymnasium env are physics and which are derived
from them; ``apply_changes`` sets them the way the env's ``__init__`` would;
``VARIANTS`` names the paper's changes.  The ``PhysicsSwitch`` wrapper and the
numba twins (``twins.params_for``) both go through ``apply_changes``, so they
cannot disagree about a variant.
"""

import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, NamedTuple

import gymnasium as gym
from gymnasium.envs.classic_control.acrobot import AcrobotEnv
from gymnasium.envs.classic_control.cartpole import CartPoleEnv

from .tasks import TASKS, task_spec


def _no_derived(env: Any) -> None:
    """Physics without derived quantities."""


def _recompute_cartpole(env: Any) -> None:
    """Derived CartPole quantities, computed exactly as ``CartPoleEnv.__init__`` computes them."""
    env.total_mass = env.masspole + env.masscart
    env.polemass_length = env.masspole * env.length


@dataclass(frozen=True)
class PhysicsModel:
    """The changeable physics of one env class.

    ``adjustable`` attributes may be set; ``derived`` ones are recomputed from them
    by ``recompute`` after every change and may not be set directly.
    """

    adjustable: tuple[str, ...]
    derived: tuple[str, ...] = ()
    recompute: Callable[[Any], None] = field(default=_no_derived)


CARTPOLE_PHYSICS = PhysicsModel(
    adjustable=(
        "gravity",
        "masscart",
        "masspole",
        "length",
        "force_mag",
        "tau",
        "theta_threshold_radians",
        "x_threshold",
    ),
    derived=("total_mass", "polemass_length"),
    recompute=_recompute_cartpole,
)

# Class attributes of AcrobotEnv; a change is set on the instance, shadowing the
# class value, so other Acrobot instances are unaffected.  LINK_LENGTH_2 only
# matters for rendering in gymnasium's dynamics, but it is a physics constant.
ACROBOT_PHYSICS = PhysicsModel(
    adjustable=(
        "dt",
        "LINK_LENGTH_1",
        "LINK_LENGTH_2",
        "LINK_MASS_1",
        "LINK_MASS_2",
        "LINK_COM_POS_1",
        "LINK_COM_POS_2",
        "LINK_MOI",
        "MAX_VEL_1",
        "MAX_VEL_2",
    ),
)

_MODELS: tuple[tuple[type, PhysicsModel], ...] = (
    (CartPoleEnv, CARTPOLE_PHYSICS),
    (AcrobotEnv, ACROBOT_PHYSICS),
)


def _numeric_attributes(env: Any) -> tuple[str, ...]:
    """Public int/float data attributes of ``env`` (its own and its classes'), without
    evaluating properties (gymnasium's ``np_random`` property would seed an RNG)."""
    names = set()
    for scope in (*type(env).__mro__, env):
        for name, value in vars(scope).items():
            if name.startswith("_") or isinstance(value, bool):
                continue
            if isinstance(value, int | float):
                names.add(name)
    return tuple(sorted(names))


def _twin_models() -> tuple[tuple[type, PhysicsModel], ...]:
    """(env class, physics model) of every registered twin (importing the twin modules)."""
    models = []
    for spec in TASKS.values():
        if spec.has_twin:
            twin = spec.twin_impl
            models.append((twin.env_class, twin.physics))
    return tuple(models)


def physics_model(env: Any) -> PhysicsModel:
    """The ``PhysicsModel`` of an unwrapped env: the one its twin declares; for other envs
    every public numeric attribute is adjustable and nothing is derived."""
    for cls, model in (*_MODELS, *_twin_models()):
        if isinstance(env, cls):
            return model
    return PhysicsModel(adjustable=_numeric_attributes(env))


def check_changes(
    model: PhysicsModel, changes: Mapping[str, float], where: str
) -> dict[str, float]:
    """``changes`` as a plain dict of floats; one ValueError naming every problem."""
    unknown = [name for name in changes if name not in model.adjustable]
    if unknown:
        derived = [name for name in unknown if name in model.derived]
        hint = (
            f" ({', '.join(derived)} {'is' if len(derived) == 1 else 'are'} derived and "
            "recomputed from its inputs; change those instead)"
            if derived
            else ""
        )
        raise ValueError(
            f"unknown physics attribute(s) {unknown} for {where}{hint}; "
            f"valid attributes: {list(model.adjustable)}"
        )
    values = {}
    for name, value in changes.items():
        try:
            values[name] = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"physics attribute {name!r} needs a number, got {value!r}") from None
    return values


def apply_changes(env: Any, changes: Mapping[str, float]) -> None:
    """Set ``changes`` on the unwrapped ``env`` and recompute its derived quantities."""
    model = physics_model(env)
    for name, value in check_changes(model, changes, type(env).__name__).items():
        setattr(env, name, value)
    model.recompute(env)


def check_switch_step(switch_step: Any) -> int:
    """A 1-based step index: the first step that runs with the changed physics."""
    if (
        isinstance(switch_step, bool)
        or not isinstance(switch_step, numbers.Integral)
        or switch_step < 1
    ):
        raise ValueError(f"switch_step must be an int >= 1, got {switch_step!r}")
    return int(switch_step)


class PhysicsSwitch(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Changes the env's physics just before the ``switch_step``-th ``step`` call of each episode.

    Steps 1..switch_step-1 are phase 1, the rest phase 2; ``info["phase"]`` reports
    it on every step (and is 1 on reset).  ``reset`` restores the physics the env
    had when it was wrapped.  Changes go to ``env.unwrapped`` via ``apply_changes``,
    so derived quantities (CartPole's ``total_mass``, ``polemass_length``) follow.
    """

    def __init__(self, env: gym.Env, changes: Mapping[str, float], switch_step: int):
        gym.utils.RecordConstructorArgs.__init__(
            self, changes=dict(changes), switch_step=switch_step
        )
        gym.Wrapper.__init__(self, env)
        model = physics_model(env.unwrapped)
        self.changes = check_changes(model, changes, type(env.unwrapped).__name__)
        self.switch_step = check_switch_step(switch_step)
        restored = (*self.changes, *model.derived)
        self._defaults = {name: getattr(env.unwrapped, name) for name in restored}
        self._steps = 0

    @property
    def phase(self) -> int:
        """1 before the switch step, 2 from it on."""
        return 2 if self._steps >= self.switch_step else 1

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        for name, value in self._defaults.items():
            setattr(self.env.unwrapped, name, value)
        self._steps = 0
        obs, info = self.env.reset(seed=seed, options=options)
        info["phase"] = self.phase
        return obs, info

    def step(self, action):
        self._steps += 1
        if self._steps == self.switch_step:
            apply_changes(self.env.unwrapped, self.changes)
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["phase"] = self.phase
        return obs, reward, terminated, truncated, info


class Variant(NamedTuple):
    """A named physics change and the step it happens at unless told otherwise."""

    changes: Mapping[str, float]
    switch_step: int


# The named variants of every task, from the task registry (envs/tasks.py and any
# conf/tasks/<task>.yaml), each switching at its task's default step.
VARIANTS: Mapping[str, Mapping[str, Variant]] = MappingProxyType(
    {
        name: MappingProxyType(
            {
                vname: Variant(MappingProxyType(dict(changes)), spec.default_switch_step)
                for vname, changes in spec.variants.items()
            }
        )
        for name, spec in TASKS.items()
        if spec.variants
    }
)


def variant_owners(variant: str) -> list[str]:
    """The tasks that have a variant of this name."""
    return [task for task, known in VARIANTS.items() if variant in known]


def task_name(task: str) -> str | None:
    """The registered task ``task`` names, by task name or gymnasium id; None for any
    other gymnasium id."""
    if task in TASKS:
        return task
    for name, spec in TASKS.items():
        if spec.gym_id == task:
            return name
    return None


def resolve_variant(
    task: str, variant: str | Mapping[str, float] | None, switch_step: int | None = None
) -> tuple[dict[str, float], int] | None:
    """``(changes, switch_step)`` for a variant name or a dict of changes; None for no variant.

    A name is looked up in ``VARIANTS[task]``; a dict is used as is and switches
    at the task's default step.  An explicit ``switch_step`` overrides either.
    Attribute names are checked where they are applied (``apply_changes``).
    """
    if variant is None:
        return None
    name = task_name(task)
    if isinstance(variant, str):
        known = VARIANTS.get(name, {})
        if variant not in known:
            if name is None:
                raise ValueError(
                    f"named variants exist only for tasks {sorted(VARIANTS)}, not {task!r}; "
                    "pass a dict of physics changes and a switch_step instead"
                )
            owners = [t for t in variant_owners(variant) if t != name]
            belongs = (
                f" ({variant!r} is a variant of task {' and '.join(map(repr, owners))})"
                if owners
                else ""
            )
            raise ValueError(
                f"unknown variant {variant!r} for task {name!r}{belongs}; "
                f"valid variants: {sorted(known)}"
            )
        changes, default_step = known[variant]
    elif isinstance(variant, Mapping):
        changes = variant
        default_step = TASKS[name].default_switch_step if name is not None else None
        if switch_step is None and default_step is None:
            raise ValueError(f"a physics change on {task!r} needs an explicit switch_step")
    else:
        raise ValueError(f"variant must be a name or a dict of changes, got {variant!r}")
    step = default_step if switch_step is None else switch_step
    return dict(changes), check_switch_step(step)


def make_env(
    task: str,
    variant: str | Mapping[str, float] | None = None,
    switch_step: int | None = None,
) -> gym.Env:
    """The real gymnasium env of ``task`` (a task name or any gymnasium id), wrapped in
    ``PhysicsSwitch`` when a variant is given.

    A registered task comes with its TimeLimit of ``TaskSpec.max_steps``.  Without a
    variant ``switch_step`` is ignored.  A task whose env needs a pip extra that is not
    installed (LunarLander: ``morphoplast[box2d]``) says so.
    """
    resolved = resolve_variant(task, variant, switch_step)
    name = task_name(task)
    try:
        if name is None:
            env = gym.make(task)
        else:
            spec = task_spec(name)
            env = gym.make(spec.gym_id, max_episode_steps=spec.max_steps)
    except gym.error.DependencyNotInstalled as exc:
        extra = task_spec(name).extra if name is not None else None
        hint = f"; install it with: pip install 'morphoplast[{extra}]'" if extra else ""
        raise ValueError(
            f"task {task!r} needs a package that is not installed ({exc}){hint}"
        ) from None
    if resolved is None:
        return env
    try:
        return PhysicsSwitch(env, *resolved)
    except ValueError:
        env.close()
        raise
