"""Plasticity rules and protocols (spec section 4).

During one environment step the controller accumulates, per edge pre -> post,
``h = sum_t post_t * pre_t`` over its T thinking iterations. After ``env.step`` returns,
a *rule* maps each edge's plastic component ``p`` to its new value; the weight moves by the
difference (``w += p_new - p``). Everything is float32, as in the reference.

A rule is a numba-compiled scalar function ``rule(p, h, w0, eta, lam) -> p_new``: p, h, w0
are float32, eta and lam the grid point's float64 values. Convert constants the way NumPy
treats a Python float beside a float32 array (compute in float64, round once to float32),
so the kernel and the plain NumPy version agree bit for bit. To add one, write it and
register it::

    @numba.njit(cache=True)
    def oja(p, h, w0, eta, lam):          # e.g. an Oja-style bounded variant
        return np.float32(1.0 - lam) * p + np.float32(eta) * (h - p * p)

    register_rule("oja", oja)

and select it with ``rule="oja"`` wherever a rule is accepted (evaluator, sweeps, GA). The
compiled rollout is specialised per rule, so a new rule costs one compilation, not speed.
``eta == 0`` must leave ``p`` at 0 for the frozen-network shortcut to be valid; a rule
that breaks this must be registered with ``frozen_at_zero_eta=False``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

ALWAYS = 0
OFF_ON = 1
PROTOCOLS = {"always": ALWAYS, "off_on": OFF_ON}
"""always: the rule runs from the first step. off_on: eta and lambda are 0 until the
environment reports phase 2; the first real update is the one right after the switch step."""


@numba.njit(cache=True)
def hebbian_decay(p, h, w0, eta, lam):
    """The published rule: ``p_new = (1 - lambda) p + eta h``; the decay pulls the plastic
    part w - w0 back to zero (not the whole weight). No clamping."""
    # (1 - lam) is formed in float64 and rounded once, as NumPy does with the reference's
    # Python-float `(1 - decay) * p` on a float32 array.
    return np.float32(1.0 - lam) * p + np.float32(eta) * h


def hebbian_decay_numpy(
    p: np.ndarray, h: np.ndarray, w0: np.ndarray, eta: float, lam: float
) -> np.ndarray:
    """The same rule as plain float32 NumPy (the oracle path)."""
    return np.float32(1.0 - lam) * p + np.float32(eta) * h


@dataclass(frozen=True)
class Rule:
    name: str
    kernel: Any  # numba dispatcher: (p, h, w0, eta, lam) -> p_new, float32
    numpy: Any  # the plain NumPy version over arrays, same signature
    frozen_at_zero_eta: bool = True


RULES: dict[str, Rule] = {}


def register_rule(
    name: str, kernel: Any, numpy_version: Any = None, frozen_at_zero_eta: bool = True
) -> Rule:
    """Make ``kernel`` available as ``rule=name``. ``numpy_version`` (arrays in, array out)
    is used by the gymnasium oracle path; by default the kernel is applied element-wise."""
    if not hasattr(kernel, "py_func"):
        raise TypeError(f"rule {name!r}: the kernel must be a numba.njit function")
    if numpy_version is None:

        def numpy_version(p, h, w0, eta, lam, _k=kernel):
            return np.array(
                [_k(a, b, c, eta, lam) for a, b, c in zip(p, h, w0, strict=True)], dtype=np.float32
            )

    rule = Rule(name, kernel, numpy_version, frozen_at_zero_eta)
    RULES[name] = rule
    return rule


def get_rule(name: str) -> Rule:
    try:
        return RULES[name]
    except KeyError:
        raise ValueError(
            f"unknown plasticity rule {name!r}; known rules: {sorted(RULES)}"
        ) from None


def protocol_code(name: str) -> int:
    try:
        return PROTOCOLS[name]
    except KeyError:
        raise ValueError(
            f"unknown protocol {name!r}; known protocols: {sorted(PROTOCOLS)}"
        ) from None


register_rule("hebbian_decay", hebbian_decay, hebbian_decay_numpy)
