"""Environment steps per second: the numba twins against gymnasium.

    python -m morphoplast.benchmarks.bench_envs      (or python benchmarks/bench_envs.py)

Three numbers per task, single thread:
- gymnasium: ``make_env(task)`` (TimeLimit, OrderEnforcing, PassiveEnvChecker),
  random actions, reset on episode end;
- twin kernel: ``env_step`` + ``env_observe`` in a numba loop, random actions,
  restarting from pre-computed initial states (what an evaluator kernel pays);
- rollout_actions: the batched Python entry point, including ``initial_states``.
"""

import time

import numpy as np
from morphoplast.envs import (
    TASKS,
    env_observe,
    env_step,
    initial_states,
    make_env,
    params_for,
    rollout_actions,
)
from numba import njit


def gymnasium_sps(task: str, n_steps: int) -> float:
    env = make_env(task)
    n_actions = TASKS[task].n_actions
    actions = np.random.default_rng(0).integers(n_actions, size=n_steps).tolist()
    env.reset(seed=0)
    episode = 0
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            episode += 1
            env.reset(seed=episode)
    return n_steps / (time.perf_counter() - start)


@njit(cache=True)
def _twin_loop(code, states, obs_dim, actions, params, max_steps):
    state = states[0].copy()
    obs = np.empty(obs_dim, dtype=np.float32)
    episode = 0
    t = 0
    checksum = 0.0
    for i in range(actions.size):
        terminated = env_step(code, state, actions[i], params)
        env_observe(code, state, obs)
        checksum += obs[0]
        t += 1
        if terminated or t >= max_steps:
            episode = (episode + 1) % states.shape[0]
            state[:] = states[episode]
            t = 0
    return checksum


def twin_kernel_sps(task: str, n_steps: int) -> float:
    spec = TASKS[task]
    states, _ = initial_states(task, range(256))
    actions = np.random.default_rng(0).integers(spec.n_actions, size=n_steps)
    params = params_for(task)
    _twin_loop(spec.code, states, spec.obs_dim, actions[:10], params, spec.max_steps)  # compile
    start = time.perf_counter()
    _twin_loop(spec.code, states, spec.obs_dim, actions, params, spec.max_steps)
    return n_steps / (time.perf_counter() - start)


def rollout_sps(task: str, n_episodes: int) -> float:
    spec = TASKS[task]
    actions = np.random.default_rng(0).integers(spec.n_actions, size=(n_episodes, spec.max_steps))
    rollout_actions(task, [0], actions[:1])  # compile
    start = time.perf_counter()
    rollout = rollout_actions(task, range(n_episodes), actions)
    return rollout.lengths.sum() / (time.perf_counter() - start)


def main() -> None:
    print(
        f"{'task':10} {'gymnasium':>14} {'twin kernel':>14} {'rollout_actions':>16} {'speed-up':>9}"
    )
    for task in TASKS:
        gym_rate = gymnasium_sps(task, 50_000 if task == "cartpole" else 20_000)
        kernel_rate = twin_kernel_sps(task, 5_000_000)
        rollout_rate = rollout_sps(task, 2_000)
        print(
            f"{task:10} {gym_rate:>12,.0f}/s {kernel_rate:>12,.0f}/s {rollout_rate:>14,.0f}/s"
            f" {kernel_rate / gym_rate:>8.0f}x"
        )


if __name__ == "__main__":
    main()
