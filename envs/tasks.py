"""The task registry: everything the project needs to know about a task, in one place
(spec sections 3 and 5, EXTENSIONS.md E1).

A task joins by one entry in ``_REGISTRY`` below: its gymnasium id, observation size,
action space, episode length, fitness scaling, strata bounds, default switch step,
named physics variants, and the module holding its numba twin (or none: it then runs on
the gymnasium path only).  The twin module builds a ``twin_base.Twin`` (step, reset,
observation, reward, parameter packing, physics model) and registers it; nothing else
changes (README, "Adding a task").

Strata bounds, fitness scaling, the default switch step and the variants are task
*configuration*: a file ``conf/tasks/<name>.yaml`` in the package, or in the directory
named by ``$MORPHOPLAST_TASK_CONF``, overrides them (see ``load_tasks``).  (Not a Hydra
group ``conf/task/``: every command already takes ``task=<name>`` as a plain value, and
the overrides must reach worker processes, which read the same files.)
"""

from __future__ import annotations

import bisect
import importlib
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

STRATA = ("weak", "low_mid", "high_mid", "near_perfect", "perfect")

CONF_DIR = Path(__file__).resolve().parents[1] / "conf" / "tasks"
CONF_ENV = "MORPHOPLAST_TASK_CONF"


@dataclass(frozen=True)
class FitnessScale:
    """Mean episode reward -> fitness: ``low`` maps to 0 and ``high`` to 1.

    Computed as ``mean / high`` when ``low == 0`` and ``1 + mean / -low`` when
    ``high == 0`` (the published CartPole and Acrobot formulas, bit for bit), else
    ``(mean - low) / (high - low)``; clipped to [0, 1] when ``clip``.
    """

    low: float
    high: float
    clip: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.low) and np.isfinite(self.high) and self.low < self.high):
            raise ValueError(f"fitness scale needs finite low < high, got {self.low}, {self.high}")

    def __call__(self, mean_reward: Any) -> Any:
        m = np.asarray(mean_reward, dtype=np.float64)
        if self.low == 0.0:
            f = m / self.high
        elif self.high == 0.0:
            f = 1.0 + m / -self.low
        else:
            f = (m - self.low) / (self.high - self.low)
        return np.clip(f, 0.0, 1.0) if self.clip else f

    def equal_bands(self, n: int = len(STRATA)) -> tuple[float, ...]:
        """Lower bounds of ``STRATA[1:]`` for ``n`` equal-width bands of this scale."""
        width = (self.high - self.low) / n
        return tuple(self.low + k * width for k in range(1, n))


@dataclass(frozen=True)
class TaskSpec:
    """Static facts about one task.

    ``strata_bounds`` are the lower bounds of ``STRATA[1:]`` on the baseline mean
    episode reward: a mean reward r belongs to ``STRATA[k]`` where k is the number
    of bounds <= r (so a bound itself belongs to the upper stratum, spec §5).
    ``n_actions``: the number of output neurons, Discrete(n)'s n or a Box's dimension.
    ``variants``: name -> physics changes, switching at ``default_switch_step``.
    ``twin``: ``"module"`` or ``"module:ATTRIBUTE"`` (default attribute ``TWIN``) under
    ``morphoplast.envs``, the registered numba twin, or None for a gymnasium-only task;
    ``code`` is the twin's tag, the argument by which compiled kernels reach it.
    ``extra``: the pip extra its gymnasium env needs.
    """

    name: str
    gym_id: str
    obs_dim: int
    n_actions: int
    max_steps: int
    min_neurons: int
    default_switch_step: int
    strata_bounds: tuple[float, ...]
    fitness: FitnessScale
    action: str = "discrete"
    action_low: tuple[float, ...] = ()
    action_high: tuple[float, ...] = ()
    variants: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    twin: str | None = None
    extra: str | None = None

    def __post_init__(self) -> None:
        if self.action not in ("discrete", "box"):
            raise ValueError(f"task {self.name}: action must be 'discrete' or 'box'")
        if self.action == "box" and not (
            len(self.action_low) == len(self.action_high) == self.n_actions
        ):
            raise ValueError(f"task {self.name}: a Box action needs n_actions bounds")
        bounds = tuple(float(b) for b in self.strata_bounds)
        if len(bounds) != len(STRATA) - 1 or any(
            a > b for a, b in zip(bounds, bounds[1:], strict=False)
        ):
            raise ValueError(
                f"task {self.name}: strata_bounds must be {len(STRATA) - 1} ascending numbers "
                f"(lower bounds of {list(STRATA[1:])}), got {list(self.strata_bounds)}"
            )
        object.__setattr__(self, "strata_bounds", bounds)
        object.__setattr__(
            self,
            "variants",
            MappingProxyType(
                {k: MappingProxyType(dict(v)) for k, v in dict(self.variants).items()}
            ),
        )

    def stratum(self, mean_reward: float) -> str:
        """The spec §5 stratum of a network with this baseline mean reward."""
        return STRATA[bisect.bisect_right(self.strata_bounds, mean_reward)]

    @property
    def continuous(self) -> bool:
        return self.action == "box"

    @property
    def has_twin(self) -> bool:
        return self.twin is not None

    @property
    def twin_impl(self):
        """The registered ``twin_base.Twin`` (imports the twin module)."""
        if self.twin is None:
            raise ValueError(
                f"task {self.name!r} has no numba twin; it runs on the gymnasium path only"
            )
        module, _, attribute = self.twin.partition(":")
        return getattr(importlib.import_module(f"{__package__}.{module}"), attribute or "TWIN")

    @property
    def code(self):
        """The twin's tag: what compiled kernels take to reach this task's twin."""
        return self.twin_impl.tag

    @property
    def action_space(self) -> str:
        if self.continuous:
            return f"Box({self.n_actions}) in [{list(self.action_low)}, {list(self.action_high)}]"
        return f"Discrete({self.n_actions})"

    @property
    def bounds_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """float64 (low, high) of a Box action space (empty for Discrete)."""
        return (
            np.asarray(self.action_low, dtype=np.float64),
            np.asarray(self.action_high, dtype=np.float64),
        )


# --- the registry -----------------------------------------------------------------------

_MC_FITNESS = FitnessScale(-200.0, -110.0)  # -110: the classic "solved" level
_MCC_FITNESS = FitnessScale(0.0, 90.0)  # 90: the documented "solved" level
_PENDULUM_FITNESS = FitnessScale(-1600.0, 0.0)
_LUNAR_FITNESS = FitnessScale(-200.0, 200.0)

_REGISTRY = (
    TaskSpec(
        name="cartpole",
        gym_id="CartPole-v1",
        obs_dim=4,
        n_actions=2,
        max_steps=500,
        min_neurons=6,
        default_switch_step=200,
        strata_bounds=(200.0, 350.0, 450.0, 475.0),
        fitness=FitnessScale(0.0, 500.0, clip=False),
        variants={"gravity_2x": {"gravity": 20.0}, "heavy_pole": {"masspole": 1.0}},
        twin="twins:CARTPOLE_TWIN",
    ),
    TaskSpec(
        name="acrobot",
        gym_id="Acrobot-v1",
        obs_dim=6,
        n_actions=3,
        max_steps=500,
        min_neurons=9,
        default_switch_step=50,
        strata_bounds=(-450.0, -300.0, -200.0, -100.0),
        fitness=FitnessScale(-500.0, 0.0),
        variants={"link2_mass_2x": {"LINK_MASS_2": 2.0}},
        twin="twins:ACROBOT_TWIN",
    ),
    TaskSpec(
        name="mountaincar",
        gym_id="MountainCar-v0",
        obs_dim=2,
        n_actions=3,
        max_steps=200,
        min_neurons=5,
        default_switch_step=100,
        strata_bounds=_MC_FITNESS.equal_bands(),
        fitness=_MC_FITNESS,
        variants={"force_half": {"force": 0.001 * 0.5}, "gravity_1_5x": {"gravity": 0.0025 * 1.5}},
        twin="twin_mountaincar",
    ),
    TaskSpec(
        name="mountaincar_continuous",
        gym_id="MountainCarContinuous-v0",
        obs_dim=2,
        n_actions=1,
        max_steps=999,
        min_neurons=3,
        default_switch_step=300,
        strata_bounds=_MCC_FITNESS.equal_bands(),
        fitness=_MCC_FITNESS,
        action="box",
        action_low=(-1.0,),
        action_high=(1.0,),
        variants={"power_half": {"power": 0.0015 * 0.5}},
        twin="twin_mountaincar_continuous",
    ),
    TaskSpec(
        name="pendulum",
        gym_id="Pendulum-v1",
        obs_dim=3,
        n_actions=1,
        max_steps=200,
        min_neurons=4,
        default_switch_step=100,
        strata_bounds=_PENDULUM_FITNESS.equal_bands(),
        fitness=_PENDULUM_FITNESS,
        action="box",
        action_low=(-2.0,),
        action_high=(2.0,),
        variants={"mass_2x": {"m": 1.0 * 2}, "gravity_1_5x": {"g": 10.0 * 1.5}},
        twin="twin_pendulum",
    ),
    TaskSpec(
        name="lunarlander",
        gym_id="LunarLander-v3",
        obs_dim=8,
        n_actions=4,
        max_steps=1000,
        min_neurons=12,
        default_switch_step=500,
        strata_bounds=_LUNAR_FITNESS.equal_bands(),
        fitness=_LUNAR_FITNESS,
        twin=None,
        extra="box2d",
    ),
)

_CONFIGURABLE = ("strata_bounds", "fitness", "default_switch_step", "variants")


def _read_yaml(path: Path) -> dict:
    from omegaconf import OmegaConf

    data = OmegaConf.to_container(OmegaConf.load(path)) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of task settings")
    return data


def _configured(spec: TaskSpec, data: dict, where: str) -> TaskSpec:
    unknown = sorted(set(data) - set(_CONFIGURABLE))
    if unknown:
        raise ValueError(
            f"{where}: unknown task setting(s) {unknown}; configurable: {list(_CONFIGURABLE)}"
        )
    changes: dict[str, Any] = {}
    try:
        if "fitness" in data:
            f = dict(data["fitness"])
            changes["fitness"] = FitnessScale(
                float(f.get("low", spec.fitness.low)),
                float(f.get("high", spec.fitness.high)),
                bool(f.get("clip", spec.fitness.clip)),
            )
        if data.get("strata_bounds") is not None:
            changes["strata_bounds"] = tuple(float(b) for b in data["strata_bounds"])
        if "default_switch_step" in data:
            changes["default_switch_step"] = int(data["default_switch_step"])
        if "variants" in data:
            changes["variants"] = {
                str(k): {str(a): float(x) for a, x in dict(v).items()}
                for k, v in dict(data["variants"]).items()
            }
        return replace(spec, **changes)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None


def load_tasks(*conf_dirs: str | Path) -> dict[str, TaskSpec]:
    """The registry with ``<dir>/<task>.yaml`` overrides applied, later dirs winning.

    A file may set ``strata_bounds`` (4 numbers, reward units), ``fitness`` ({low, high,
    clip}), ``default_switch_step`` and ``variants`` ({name: {attribute: value}},
    replacing the task's named variants).  A file for an unknown task, or an unknown
    key, is an error naming the file.
    """
    tasks = {spec.name: spec for spec in _REGISTRY}
    for conf_dir in conf_dirs:
        directory = Path(conf_dir)
        if not directory.is_dir():
            continue
        for path in sorted(directory.glob("*.yaml")):
            name = path.stem
            if name not in tasks:
                raise ValueError(
                    f"{path}: no task {name!r} to configure; known tasks: {sorted(tasks)}"
                )
            tasks[name] = _configured(tasks[name], _read_yaml(path), str(path))
    return tasks


def _conf_dirs() -> tuple[str | Path, ...]:
    extra = os.environ.get(CONF_ENV)
    return (CONF_DIR, *([extra] if extra else []))


TASKS: dict[str, TaskSpec] = load_tasks(*_conf_dirs())


def task_spec(task: str) -> TaskSpec:
    """``TASKS[task]``, with an error that lists the known tasks."""
    try:
        return TASKS[task]
    except (KeyError, TypeError):
        raise ValueError(f"unknown task {task!r}; known tasks: {sorted(TASKS)}") from None


def twin_tasks() -> list[str]:
    """The tasks with a numba twin (the compiled evaluator's tasks)."""
    return [name for name, spec in TASKS.items() if spec.has_twin]


def task_fitness(task: str, mean_reward: Any) -> Any:
    """The task's fitness of a mean episode reward (``TaskSpec.fitness``)."""
    return task_spec(task).fitness(mean_reward)
