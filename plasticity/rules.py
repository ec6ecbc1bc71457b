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

import dis
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._jit import njit
from ..evaluation.controller.intrinsics import fma_f32

ALWAYS = 0
OFF_ON = 1
PROTOCOLS = {"always": ALWAYS, "off_on": OFF_ON}
"""always: the rule runs from the first step. off_on: eta and lambda are 0 until the
environment reports phase 2; the first real update is the one right after the switch step."""


@njit(cache=True)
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
    general: bool = False  # the general signature (named parameters, see below)
    params: tuple[str, ...] = ()  # named parameters beyond eta and lambda, theta's order
    defaults: tuple[float, ...] = ()
    reward_beta: str | None = None  # the parameter of the running reward mean, if any
    check: Any = None  # check(values: dict name -> array) raises on refused values
    needs_dominant: bool = False  # reads each edge source's dominant morphogen (tag)
    reads_sums: int = 7  # bits 1, 2, 4: reads a, b, q (the compiled kernel skips the others)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Every parameter a grid point may set: eta, lambda and the named ones (the
        published rule also takes ``w_max``)."""
        extra = ("w_max",) if self.name == "hebbian_decay" and not self.general else ()
        return ("eta", "lambda") + self.params + extra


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


def rule_values(name: str, given: dict | None, n: int) -> dict[str, np.ndarray]:
    """The named parameters of rule ``name`` for n points: ``given`` (name -> scalar or n
    values) over the defaults, as float64 arrays. An unknown rule lists the known ones, a
    parameter the rule does not have is named, and NaN or infinite values (w_max may be
    inf) are refused, all before any work."""
    rule = get_rule(name)
    given = dict(given or {})
    names = rule.params if rule.general else ("w_max",) if name == "hebbian_decay" else ()
    defaults = rule.defaults if rule.general else (float("inf"),) * len(names)
    unknown = sorted(set(given) - set(names))
    if unknown:
        raise ValueError(
            f"rule {name!r} has no parameter {unknown[0]!r}; its parameters: "
            f"{['eta', 'lambda', *names]}"
        )
    values = {}
    for key, default in zip(names, defaults, strict=True):
        try:
            v = np.asarray(given.get(key, default), dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"rule {name!r}: parameter {key!r} must be numbers") from None
        v = np.broadcast_to(v, (n,)).copy() if v.ndim == 0 else v
        if v.shape != (n,):
            raise ValueError(f"rule {name!r}: parameter {key!r} has {v.size} values, not {n}")
        if key == "w_max":
            if np.isnan(v).any() or (v <= 0).any():
                raise ValueError(f"rule {name!r}: w_max must be > 0 (inf: no clip), got {v}")
        elif not np.isfinite(v).all():
            raise ValueError(f"rule {name!r}: parameter {key!r} must be finite, got {v}")
        values[key] = v
    if rule.check is not None:
        rule.check(values)
    return values


def runnable_rule(name: str, values: dict[str, np.ndarray]) -> Rule:
    """The rule the kernels run: the published rule stays on its own compiled path unless
    it is given a finite ``w_max``."""
    rule = get_rule(name)
    if name == "hebbian_decay" and not rule.general and "w_max" in values:
        if np.isfinite(values["w_max"]).any():
            return GENERAL_HEBBIAN
    return rule


def protocol_code(name: str) -> int:
    try:
        return PROTOCOLS[name]
    except KeyError:
        raise ValueError(
            f"unknown protocol {name!r}; known protocols: {sorted(PROTOCOLS)}"
        ) from None


register_rule("hebbian_decay", hebbian_decay, hebbian_decay_numpy)


# --------------------------------------------------------------------------
# Rules with named parameters (EXTENSIONS.md E2)
# --------------------------------------------------------------------------
#
# A *general* rule is a numba scalar function with the signature
#
#     rule(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn) -> (p_new, e_new)
#
# per (edge, episode) after each env.step: p the plastic part, e the edge's eligibility
# (float32, starts at 0; rules without one return it unchanged), h = sum_t post_t pre_t,
# a = sum_t pre_t, b = sum_t post_t, q = sum_t post_t^2 (float32, summed over the T
# iterations in order), w the weight during the step, w0 the developed weight, T the
# thinking steps, eta and lam the point's float64 values, theta the point's named
# parameters (float64, in the rule's declared order), tag the dominant morphogen of the
# edge's source neuron, mr = r_t - rbar (the reward factor; rbar is tracked only for a
# rule that declares ``reward_beta``), mn the modulatory neuron's state (1.0 if none).
# Its NumPy version takes the same arguments with arrays for the per-edge ones and
# returns (p_new, e_new) arrays; compiled and NumPy must agree bit for bit.
# Every general rule accepts ``w_max`` (default inf): after the update |w0 + p| is clipped
# to w_max (p_new = +-f32(w_max) - w0 where w0 + p_new leaves the band).


@njit(inline="always", cache=True)
def _mul(a, b):
    """round(a * b) in float32, as fma(a, b, -0): the same bits as the product, without the
    slow subnormal assists of a plain float32 multiply."""
    return fma_f32(a, b, np.float32(-0.0))


@njit(inline="always", cache=True)
def _add(a, b):
    """round(a + b) in float32, as fma(a, 1, b) (same bits; no subnormal assists)."""
    return fma_f32(a, np.float32(1.0), b)


@njit(inline="always", cache=True)
def _decay_plus(p, lam, c, s):
    """f32(1 - lam) * p + c * s, each product and the sum rounded once (NumPy's order)."""
    return _add(_mul(np.float32(1.0 - lam), p), _mul(c, s))


MAX_MORPHOGEN_GAINS = 8
"""``morphogen_signed`` has gains g0..g7 (its kernel writes out a select per gain); a neuron
whose dominant morphogen is beyond them (never with the published 3-4 morphogens) uses the
last one."""


@njit(cache=True)
def abcd(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
    """p <- (1 - lam) p + eta (A h + B a + C b + D T), the combination in float32 with
    terms of coefficient 0 left out, so A=1, B=C=D=0 is ``hebbian_decay`` bit for bit."""
    # every term computed, the zero-coefficient ones dropped by selects (no branches, so
    # the per-lane loop stays vectorised)
    s = _mul(np.float32(theta[0]), h)
    s1 = _add(s, _mul(np.float32(theta[1]), a))
    s = s1 if theta[1] != 0.0 else s
    s2 = _add(s, _mul(np.float32(theta[2]), b))
    s = s2 if theta[2] != 0.0 else s
    s3 = _add(s, np.float32(theta[3] * T))
    s = s3 if theta[3] != 0.0 else s
    return _decay_plus(p, lam, np.float32(eta), s), e


def abcd_numpy(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
    s = np.float32(theta[0]) * h
    if theta[1] != 0.0:
        s = s + np.float32(theta[1]) * a
    if theta[2] != 0.0:
        s = s + np.float32(theta[2]) * b
    if theta[3] != 0.0:
        s = s + np.float32(theta[3] * T)
    return np.float32(1.0 - lam) * p + np.float32(eta) * s, e


@njit(cache=True)
def oja(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
    """p <- (1 - lam) p + eta (h - q w), float32, w the weight during the step."""
    return _decay_plus(p, lam, np.float32(eta), _add(h, -_mul(q, w))), e


def oja_numpy(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
    return np.float32(1.0 - lam) * p + np.float32(eta) * (h - q * w), e


@njit(cache=True)
def morphogen_signed(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
    """p <- (1 - lam) p + eta_e h, eta_e = eta * g[dominant morphogen of the source]
    (formed in float64, rounded once)."""
    # the gain by selects written out, one per gain (MAX_MORPHOGEN_GAINS of them), not by
    # a run-time tuple index: that, in a loop over the gains too, makes the tuple a stack
    # array and keeps the per-lane loop scalar (an update 3x slower)
    g = theta[0]
    g = theta[1] if tag == 1 else g
    g = theta[2] if tag == 2 else g
    g = theta[3] if tag == 3 else g
    g = theta[4] if tag == 4 else g
    g = theta[5] if tag == 5 else g
    g = theta[6] if tag == 6 else g
    g = theta[7] if tag >= 7 else g  # beyond the gains: the last one
    return _decay_plus(p, lam, np.float32(eta * g), h), e


def morphogen_signed_numpy(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
    g = np.asarray(theta)[np.minimum(tag, MAX_MORPHOGEN_GAINS - 1)]
    return np.float32(1.0 - lam) * p + (eta * g).astype(np.float32) * h, e


@njit(cache=True)
def modulated(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
    """Three-factor: E <- (1 - 1/tau) E + h; p <- (1 - lam) p + eta m E, m = mr (reward,
    ``neuron`` = 0) or mn (the modulatory neuron, ``neuron`` = 1); eta m in float64."""
    e_new = _add(_mul(np.float32(1.0 - 1.0 / theta[0]), e), h)
    m = mn if theta[2] != 0.0 else mr
    return _decay_plus(p, lam, np.float32(eta * m), e_new), e_new


def modulated_numpy(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
    e_new = np.float32(1.0 - 1.0 / theta[0]) * e + h
    m = float(mn) if theta[2] != 0.0 else float(mr)
    return np.float32(1.0 - lam) * p + np.float32(eta * m) * e_new, e_new


@njit(cache=True)
def hebbian_decay_general(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
    """``hebbian_decay`` in the general signature (run when it is given ``w_max``)."""
    return _decay_plus(p, lam, np.float32(eta), h), e


def hebbian_decay_general_numpy(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
    return np.float32(1.0 - lam) * p + np.float32(eta) * h, e


def _check_modulated(values: dict[str, np.ndarray]) -> None:
    if (values["tau"] < 1.0).any():
        raise ValueError("modulated: tau must be >= 1 (E decays by 1 - 1/tau)")
    if not np.isin(values["neuron"], (0.0, 1.0)).all():
        raise ValueError("modulated: neuron must be 0 (reward factor) or 1 (modulatory neuron)")


def _check_gains(values: dict[str, np.ndarray]) -> None:
    for key, v in values.items():
        if key != "w_max" and (np.abs(v) > 1.0).any():
            raise ValueError(f"morphogen_signed: gain {key!r} must lie in [-1, 1], got {v}")


def reads_arguments(func, positions) -> bool:
    """Whether ``func``'s body reads any of its positional arguments at ``positions``
    (from its bytecode). The compiled kernel accumulates each neuron sum (a, b, q) only
    for the rules that read it: a rule would otherwise pay up to a fifth of each thinking
    iteration for values it ignores."""
    code = func.__code__
    names = {code.co_varnames[i] for i in positions}
    if names & set(code.co_cellvars):  # captured by an inner function: assume read
        return True
    for ins in dis.get_instructions(func):
        if ins.opname.startswith("LOAD_FAST"):  # LOAD_FAST_LOAD_FAST (3.12+) loads a pair
            loaded = ins.argval if isinstance(ins.argval, tuple) else (ins.argval,)
            if names & set(loaded):
                return True
    return False


def register_general_rule(
    name: str,
    kernel: Any,
    numpy_version: Any,
    params: dict[str, float],
    reward_beta: str | None = None,
    check: Any = None,
    needs_dominant: bool = False,
) -> Rule:
    """Make a general rule (signature above) available as ``rule=name`` with the named
    parameters ``params`` (name -> default; ``w_max`` is added). ``reward_beta`` names the
    parameter the kernel's running reward mean uses; ``check(values)`` may refuse values;
    ``needs_dominant``: the rule reads ``tag`` (networks must carry ``dominant``)."""
    if not hasattr(kernel, "py_func"):
        raise TypeError(f"rule {name!r}: the kernel must be a numba.njit function")
    names = tuple(params) + ("w_max",)
    if len(set(names)) != len(names) or {"eta", "lambda", "decay"} & set(names):
        raise ValueError(f"rule {name!r}: parameter names {names} repeat or shadow eta/lambda")
    defaults = tuple(float(v) for v in params.values()) + (float("inf"),)
    rule = Rule(
        name,
        kernel,
        numpy_version,
        True,
        general=True,
        params=names,
        defaults=defaults,
        reward_beta=reward_beta,
        check=check,
        needs_dominant=needs_dominant,
        reads_sums=sum(
            bit
            for bit, position in ((1, 3), (2, 4), (4, 5))  # a, b, q in the general signature
            if reads_arguments(kernel.py_func, (position,))
        ),
    )
    RULES[name] = rule
    return rule


register_general_rule("abcd", abcd, abcd_numpy, {"A": 1.0, "B": 0.0, "C": 0.0, "D": 0.0})
register_general_rule("oja", oja, oja_numpy, {})
register_general_rule(
    "morphogen_signed",
    morphogen_signed,
    morphogen_signed_numpy,
    {f"g{k}": 1.0 for k in range(MAX_MORPHOGEN_GAINS)},
    check=_check_gains,
    needs_dominant=True,
)
register_general_rule(
    "modulated",
    modulated,
    modulated_numpy,
    {"tau": 10.0, "beta": 0.1, "neuron": 0.0},
    reward_beta="beta",
    check=_check_modulated,
)
GENERAL_HEBBIAN = Rule(
    "hebbian_decay",
    hebbian_decay_general,
    hebbian_decay_general_numpy,
    True,
    general=True,
    params=("w_max",),
    defaults=(float("inf"),),
    reads_sums=0,
)
