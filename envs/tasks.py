"""The two benchmark tasks and what the rest of the project needs to know (spec §3, §5)."""

import bisect
from dataclasses import dataclass

STRATA = ("weak", "low_mid", "high_mid", "near_perfect", "perfect")


@dataclass(frozen=True)
class TaskSpec:
    """Static facts about one task.

    ``strata_bounds`` are the lower bounds of ``STRATA[1:]`` on the baseline mean
    episode reward: a mean reward r belongs to ``STRATA[k]`` where k is the number
    of bounds <= r (so a bound itself belongs to the upper stratum, spec §5).
    ``code`` identifies the task inside compiled kernels (``twins.env_step``).
    """

    name: str
    gym_id: str
    code: int
    obs_dim: int
    n_actions: int
    max_steps: int
    min_neurons: int
    default_switch_step: int
    strata_bounds: tuple[float, float, float, float]

    def stratum(self, mean_reward: float) -> str:
        """The spec §5 stratum of a network with this baseline mean reward."""
        return STRATA[bisect.bisect_right(self.strata_bounds, mean_reward)]


CARTPOLE = 0
ACROBOT = 1

TASKS: dict[str, TaskSpec] = {
    "cartpole": TaskSpec(
        name="cartpole",
        gym_id="CartPole-v1",
        code=CARTPOLE,
        obs_dim=4,
        n_actions=2,
        max_steps=500,
        min_neurons=6,
        default_switch_step=200,
        strata_bounds=(200.0, 350.0, 450.0, 475.0),
    ),
    "acrobot": TaskSpec(
        name="acrobot",
        gym_id="Acrobot-v1",
        code=ACROBOT,
        obs_dim=6,
        n_actions=3,
        max_steps=500,
        min_neurons=9,
        default_switch_step=50,
        strata_bounds=(-450.0, -300.0, -200.0, -100.0),
    ),
}


def task_spec(task: str) -> TaskSpec:
    """``TASKS[task]``, with an error that lists the known tasks."""
    try:
        return TASKS[task]
    except KeyError:
        raise ValueError(f"unknown task {task!r}; known tasks: {sorted(TASKS)}") from None
