"""The compiled rollout: one network x a batch of (eta, lambda, protocol) points x seeds.

Each (point, seed) episode runs to its end inside one numba call; an episode that ends
early costs nothing further. The arithmetic is the reference's float32 controller
(:mod:`morphoplast.controller`, bit-exact with NumPy) on the float64 gymnasium twins
(:mod:`morphoplast.envs.twins`, bit-exact with gymnasium), with the plasticity rule of
spec section 4 applied after every ``env.step``.

``rollout_points(rule, ...)`` takes the rule as a compiled function, so any registered rule
works; ``rollout_hebbian_decay`` is the published rule bound in, cached on disk.
"""

from __future__ import annotations

import numba
import numpy as np

from ..controller import matvec_tanh
from ..envs.twins import env_observe, env_reward, env_step
from ..plasticity.rules import OFF_ON, hebbian_decay

F32 = np.float32

# Per-episode statistics, the last axis of the ``stats`` output array.
TOTAL, PHASE1, LENGTH, PHASE1_LENGTH, DW1, DW2 = range(6)
N_STATS = 6


@numba.njit(cache=True)
def think(plan, w, x, y, thinking_steps, h, post, pre, plastic):
    """T iterations of ``x <- tanh(W x)`` (y is scratch); with ``plastic``, also
    ``h += post * pre`` per edge. The final state ends up in the caller's ``x``."""
    for _ in range(thinking_steps):
        matvec_tanh(plan, w, x, y)
        if plastic:
            for e in range(h.size):
                h[e] += y[post[e]] * x[pre[e]]
        x, y = y, x
    if thinking_steps % 2 == 1:  # the last result sits in the caller's y
        y[:] = x


@numba.njit(cache=True)
def first_argmax(x, outputs):
    """Index into ``outputs`` of the largest state; the first one on ties."""
    best = 0
    for k in range(1, outputs.size):
        if x[outputs[k]] > x[outputs[best]]:
            best = k
    return best


@numba.njit(cache=True)
def rollout_points(rule, code, plan, w0, inputs, outputs, thinking_steps, etas, decays,
                   protocols, plastic_points, states0, obs0, params1, params2, switch_step,
                   max_steps, stats):
    """Fill ``stats[point, episode, :]`` (see the module constants) for every pair."""
    n = plan.meta[1]
    n_edges = w0.size
    post, pre = plan.post, plan.pre
    x = np.zeros(n, dtype=F32)
    y = np.zeros(n, dtype=F32)
    w = np.empty(n_edges, dtype=F32)
    p = np.empty(n_edges, dtype=F32)
    h = np.zeros(n_edges, dtype=F32)
    state = np.empty(states0.shape[1])
    obs = np.empty(obs0.shape[1], dtype=F32)
    for i in range(etas.size):
        plastic = plastic_points[i]
        off_on = protocols[i] == OFF_ON
        for s in range(states0.shape[0]):
            w[:] = w0
            p[:] = 0.0
            x[:] = 0.0
            state[:] = states0[s]
            obs[:] = obs0[s]
            total = 0.0
            phase1 = 0.0
            phase1_length = 0
            dw1 = 0.0
            dw2 = 0.0
            length = 0
            for t in range(1, max_steps + 1):
                for k in range(inputs.size):
                    x[inputs[k]] = obs[k]
                if plastic:
                    h[:] = 0.0
                think(plan, w, x, y, thinking_steps, h, post, pre, plastic)
                action = first_argmax(x, outputs)
                in_phase2 = t >= switch_step
                terminated = env_step(code, state, action, params2 if in_phase2 else params1)
                env_observe(code, state, obs)
                reward = env_reward(code, terminated)
                total += reward
                length = t
                if not in_phase2:
                    phase1 += reward
                    phase1_length = t
                # OFF->ON: eta = lambda = 0 (no change at all) until phase 2.
                if plastic and n_edges > 0 and (in_phase2 or not off_on):
                    change = 0.0
                    for e in range(n_edges):
                        p_new = rule(p[e], h[e], w0[e], etas[i], decays[i])
                        delta = p_new - p[e]
                        w[e] += delta
                        p[e] = p_new
                        change += abs(delta)
                    if in_phase2:
                        dw2 += change / n_edges
                    else:
                        dw1 += change / n_edges
                if terminated or t >= max_steps:
                    break
            stats[i, s, TOTAL] = total
            stats[i, s, PHASE1] = phase1
            stats[i, s, LENGTH] = length
            stats[i, s, PHASE1_LENGTH] = phase1_length
            stats[i, s, DW1] = dw1
            stats[i, s, DW2] = dw2


@numba.njit(cache=True)
def rollout_hebbian_decay(code, plan, w0, inputs, outputs, thinking_steps, etas, decays,
                          protocols, plastic_points, states0, obs0, params1, params2,
                          switch_step, max_steps, stats):
    """``rollout_points`` with the published rule compiled in (cacheable on disk)."""
    rollout_points(hebbian_decay, code, plan, w0, inputs, outputs, thinking_steps, etas,
                   decays, protocols, plastic_points, states0, obs0, params1, params2,
                   switch_step, max_steps, stats)


COMPILED_RULES = {"hebbian_decay": rollout_hebbian_decay}
