"""The evaluator: a network x a batch of plasticity points x a list of seeds -> episodes.

Every other part of the project (GA fitness, sweeps, controls, ``morphoplast evaluate``)
calls :func:`evaluate`. Points with eta = 0 are the frozen network whatever their lambda or
protocol, so they are run once and shared (the baseline costs one point, not one per
grid point). Backends: ``"compiled"`` (default) runs the lockstep kernel of
:mod:`.rollout`; ``"scalar"`` its plain one-episode-at-a-time twin, which tests compare it
with; ``"gym"`` the same episodes on the real gymnasium environments with the plain NumPy
controller (the oracle; slow); ``"fast"``, opt-in, the lockstep kernel on the fast form
of :mod:`.controller.fast` (faster on CartPole, not the reference's bits; on the networks
whose reference sum is sequential, the Acrobot ones, the exact kernels, which are faster
there: ``fast_form``). A task without a numba twin (LunarLander) always runs on the
gymnasium path.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, partial
from itertools import product

import numpy as np

from ..development.network import Network
from ..envs.physics import make_env, resolve_variant
from ..envs.tasks import TaskSpec, task_spec
from ..envs.tasks import task_fitness as task_fitness
from ..envs.twins import initial_states, variant_params
from ..plasticity.rules import (
    ALWAYS,
    get_rule,
    hebbian_decay,
    protocol_code,
    rule_values,
    runnable_rule,
)
from . import rollout as R
from .controller import (
    prepare_fast,
    prepare_lanes,
    prepare_matvec,
    restrict_plan,
    rows_reaching,
    uses_sequential_sum,
)

DEFAULT_SEEDS = tuple(range(42, 62))


@dataclass(frozen=True)
class Points:
    """P plasticity settings: eta, lambda (``decay``) and protocol code per point, and
    the rule's named parameters (``params``: name -> P values; a rule's defaults fill the
    ones not given; see ``plasticity.rules.rule_values``)."""

    eta: np.ndarray
    decay: np.ndarray
    protocol: np.ndarray
    params: dict | None = None

    def __post_init__(self) -> None:
        eta = np.atleast_1d(np.asarray(self.eta, dtype=np.float64))
        decay = np.atleast_1d(np.asarray(self.decay, dtype=np.float64))
        protocol = np.broadcast_to(np.asarray(self.protocol, dtype=np.int64), eta.shape).copy()
        if eta.shape != decay.shape or eta.ndim != 1:
            raise ValueError(f"eta {eta.shape} and decay {decay.shape} must be equal 1-D")
        if not (np.isfinite(eta).all() and np.isfinite(decay).all()):
            raise ValueError("eta and decay must be finite")
        object.__setattr__(self, "eta", eta)
        object.__setattr__(self, "decay", decay)
        object.__setattr__(self, "protocol", protocol)
        params = {}
        for key, v in dict(self.params or {}).items():
            try:
                v = np.asarray(v, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"parameter {key!r} must be numbers, got {v!r}") from None
            v = np.broadcast_to(v, eta.shape).copy() if v.ndim == 0 else v
            if v.shape != eta.shape:
                raise ValueError(f"parameter {key!r} has shape {v.shape}, eta {eta.shape}")
            if np.isnan(v).any() or (key != "w_max" and not np.isfinite(v).all()):
                raise ValueError(f"parameter {key!r} must be finite, got {v.tolist()}")
            params[str(key)] = v
        object.__setattr__(self, "params", params)

    @classmethod
    def grid(cls, etas, decays, protocol: str = "always", params: dict | None = None) -> Points:
        """The eta x decay (x each named parameter, in the order given) product,
        eta-major (the published grid order when there are no named parameters)."""
        names = list(params or {})
        axes = [[float(e) for e in etas], [float(d) for d in decays]]
        axes += [[float(v) for v in np.atleast_1d(params[k])] for k in names]
        rows = list(product(*axes))
        if not rows:
            raise ValueError(
                "a grid needs at least one eta and one decay value (and one value of every "
                "named parameter)"
            )
        cols = list(zip(*rows, strict=True))
        extra = {k: np.array(cols[2 + i]) for i, k in enumerate(names)}
        return cls(np.array(cols[0]), np.array(cols[1]), protocol_code(protocol), extra)

    @classmethod
    def one(
        cls, eta: float = 0.0, decay: float = 0.0, protocol: str = "always", params=None
    ) -> Points:
        """One point; ``params``: the rule's named parameters (name -> value)."""
        params = {k: [v] for k, v in (params or {}).items()}
        return cls(np.array([eta]), np.array([decay]), protocol_code(protocol), params)

    def __len__(self) -> int:
        return self.eta.size

    def frozen(self, rule: str = "hebbian_decay") -> np.ndarray:
        """Which points are the frozen network (eta = 0, the rule leaves p at 0 and no
        finite ``w_max`` clips the developed weights)."""
        if not get_rule(rule).frozen_at_zero_eta:
            return np.zeros(len(self), dtype=bool)
        frozen = self.eta == 0.0
        if "w_max" in self.params:
            frozen &= ~np.isfinite(self.params["w_max"])
        return frozen

    def rule_values(self, rule: str) -> dict[str, np.ndarray]:
        """Every named parameter of ``rule`` per point (defaults filled; validated)."""
        return rule_values(rule, self.params, len(self))


@dataclass(frozen=True)
class Episodes:
    """What every network is evaluated on: task, reset seeds, physics switch, rule."""

    task: str
    seeds: tuple[int, ...] = DEFAULT_SEEDS
    variant: str | dict | None = None
    switch_step: int | None = None
    rule: str = "hebbian_decay"
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        task_spec(self.task)  # unknown task: fail here, before any work
        get_rule(self.rule)
        seeds = tuple(int(s) for s in np.atleast_1d(np.asarray(self.seeds)))
        if not seeds or min(seeds) < 0:
            raise ValueError(f"seeds must be a non-empty list of non-negative integers: {seeds}")
        object.__setattr__(self, "seeds", seeds)
        if self.spec.has_twin:
            _ = self.physics  # resolve the variant now so a bad one fails early
        else:
            resolve_variant(self.task, self.variant, self.switch_step)

    @property
    def spec(self) -> TaskSpec:
        return task_spec(self.task)

    @cached_property
    def physics(self) -> tuple[np.ndarray, np.ndarray, int]:
        """(phase-1 params, phase-2 params, 1-based switch step) for the twin."""
        return variant_params(self.task, self.variant, self.switch_step)

    @cached_property
    def starts(self) -> tuple[np.ndarray, np.ndarray]:
        """Initial twin states and observations, one per seed."""
        return initial_states(self.task, self.seeds)


@dataclass(frozen=True)
class Evaluation:
    """Per-(point, episode) results, arrays of shape (P, S). ``evaluated`` is False for a
    network below the task's minimum size (every array then holds NaN). The derived
    arrays are computed once: a sweep reads them point by point, and recomputing them
    (under ``np.errstate``) for each of 75 points took about 2 ms per network."""

    points: Points
    seeds: tuple[int, ...]
    rewards: np.ndarray
    phase1_rewards: np.ndarray
    lengths: np.ndarray
    phase1_lengths: np.ndarray
    dw1_sum: np.ndarray  # summed per-step mean |delta w| in phase 1
    dw2_sum: np.ndarray
    evaluated: bool = True

    @cached_property
    def phase2_rewards(self) -> np.ndarray:
        return self.rewards - self.phase1_rewards

    @cached_property
    def mean_abs_dw(self) -> np.ndarray:
        """Mean over an episode's steps of the per-step mean |delta w| over edges."""
        return _ratio(self.dw1_sum + self.dw2_sum, self.lengths)

    @cached_property
    def phase1_mean_abs_dw(self) -> np.ndarray:
        return _ratio(self.dw1_sum, self.phase1_lengths)

    @cached_property
    def phase2_mean_abs_dw(self) -> np.ndarray:
        return _ratio(self.dw2_sum, self.lengths - self.phase1_lengths)

    def mean_rewards(self) -> np.ndarray:
        return self.rewards.mean(axis=1)

    def fitness(self, task: str) -> np.ndarray:
        """Fitness per point (spec section 5); 0 for a network that was not evaluated."""
        if not self.evaluated:
            return np.zeros(len(self.points))
        return task_fitness(task, self.mean_rewards())


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den; 0 where den is 0 (a phase without steps), unless num is NaN (not
    computed: ``weight_changes=False``)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.maximum(den, 1), num * 0.0)


def is_evaluable(net: Network, spec: TaskSpec) -> bool:
    return net.n_neurons >= max(spec.min_neurons, spec.obs_dim, spec.n_actions)


def check_backend(backend: str) -> str:
    """``backend`` if it is one of ``BACKENDS``, else a ValueError naming the choices."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose from {sorted(BACKENDS)}")
    return backend


def check_network_fits(net: Network, spec: TaskSpec) -> None:
    """A ValueError unless ``net`` has the task's inputs and enough outputs for its action
    space (``morphoplast evaluate`` makes it an error line; the GA's too-small networks are
    not evaluated and get fitness 0 instead, see ``is_evaluable``)."""
    if net.outputs.size < spec.n_actions:
        raise ValueError(
            f"the network has {net.outputs.size} output neuron(s) ({net.n_neurons} neurons); "
            f"task {spec.name!r} needs {spec.n_actions} for its action space "
            f"{spec.action_space}"
        )
    if net.outputs.size != spec.n_actions or net.inputs.size != spec.obs_dim:
        raise ValueError(
            f"the network has {net.inputs.size} inputs / {net.outputs.size} outputs; "
            f"task {spec.name!r} needs {spec.obs_dim} / {spec.n_actions}"
        )


def evaluate(
    net: Network,
    episodes: Episodes,
    points: Points,
    backend: str = "compiled",
    weight_changes: bool = True,
) -> Evaluation:
    """Run every (point, seed) episode of ``net``; frozen points are computed once.

    weight_changes=False: the |delta w| sums are not computed (NaN), and the kernels run
    only the neurons with a path to an output and the edges into them: nothing else can
    reach the actions (``controller.rows_reaching``), so every reward and length has the
    same bits, in less time (competent published Acrobot networks: 29% of the edges on
    average, 12% in the median; CartPole: 69%). GA fitness needs no more. An evaluation
    without a plastic point takes this path anyway (its |delta w| is 0 without computing
    it). Rules with named parameters (which may read a modulatory neuron or neuron sums)
    always run the whole network.
    """
    check_backend(backend)
    spec = episodes.spec
    if not spec.has_twin:
        backend = "gym"
    n_points, n_seeds = len(points), len(episodes.seeds)
    if not is_evaluable(net, spec):
        nan = np.full((n_points, n_seeds), np.nan)
        return Evaluation(points, episodes.seeds, nan, nan, nan, nan, nan, nan, evaluated=False)
    check_network_fits(net, spec)
    values = points.rule_values(episodes.rule)
    rule = runnable_rule(episodes.rule, values)
    if rule.general:
        ev = _evaluate_general(net, episodes, points, rule, values, backend)
        if not weight_changes:
            ev.dw1_sum[:], ev.dw2_sum[:] = np.nan, np.nan
        return ev
    frozen = points.frozen(episodes.rule)
    # one row per distinct effective setting: the frozen network, then each plastic point
    keys = [
        None if f else (e, d, int(pr))
        for f, e, d, pr in zip(frozen, points.eta, points.decay, points.protocol, strict=True)
    ]
    unique = list(dict.fromkeys(keys))
    row_of = np.array([unique.index(k) for k in keys])
    etas = np.array([0.0 if k is None else k[0] for k in unique])
    decays = np.array([0.0 if k is None else k[1] for k in unique])
    protocols = np.array([ALWAYS if k is None else k[2] for k in unique], dtype=np.int64)
    plastic = np.array([k is not None for k in unique])
    outputs_only = not weight_changes or not plastic.any()
    run = BACKENDS[backend]
    if outputs_only and backend != "gym":
        run = partial(run, rows=rows_reaching(net.n_neurons, net.post, net.pre, net.outputs))
    stats = run(net, episodes, etas, decays, protocols, plastic)[row_of]
    if not weight_changes:
        stats[..., [R.DW1, R.DW2]] = np.nan
    return Evaluation(
        points, episodes.seeds,
        rewards=stats[..., R.TOTAL], phase1_rewards=stats[..., R.PHASE1],
        lengths=stats[..., R.LENGTH], phase1_lengths=stats[..., R.PHASE1_LENGTH],
        dw1_sum=stats[..., R.DW1], dw2_sum=stats[..., R.DW2],
    )  # fmt: skip


def modulatory_neuron(net: Network) -> int:
    """State index of the modulatory neuron (E2): the hidden neuron (neither input nor
    output) of largest in-degree, ties -> lowest id; -1 when there is none."""
    hidden = np.ones(net.n_neurons, dtype=bool)
    hidden[net.inputs] = False
    hidden[net.outputs] = False
    if not hidden.any():
        return -1
    degree = np.bincount(net.post, minlength=net.n_neurons)
    degree = np.where(hidden, degree, -1)
    return int(np.argmax(degree))  # first maximum = lowest state index = lowest id


def edge_tags(net: Network, rule) -> np.ndarray:
    """Per edge (network order) the dominant morphogen of its source neuron; a rule that
    reads it needs a network that carries ``dominant`` (from development)."""
    dominant = net.dominant
    if dominant is None:
        if rule.needs_dominant:
            raise ValueError(
                f"rule {rule.name!r} needs each neuron's dominant morphogen: develop the "
                "network from a genome (or a develop record that has 'dominant')"
            )
        return np.zeros(net.n_edges, dtype=np.int64)
    return np.asarray(dominant, dtype=np.int64)[net.pre]


def _evaluate_general(net, episodes, points, rule, values, backend) -> Evaluation:
    """``evaluate`` for a rule with named parameters (frozen points shared as usual)."""
    names = rule.params
    theta_all = np.column_stack([values[k] for k in names]) if names else np.zeros((len(points), 0))
    frozen = points.frozen(episodes.rule)
    keys = [
        None if f else (e, d, int(pr), tuple(th.tolist()))
        for f, e, d, pr, th in zip(
            frozen, points.eta, points.decay, points.protocol, theta_all, strict=True
        )
    ]
    unique = list(dict.fromkeys(keys))
    row_of = np.array([unique.index(k) for k in keys])
    defaults = np.array(rule.defaults, dtype=np.float64)
    etas = np.array([0.0 if k is None else k[0] for k in unique])
    decays = np.array([0.0 if k is None else k[1] for k in unique])
    protocols = np.array([ALWAYS if k is None else k[2] for k in unique], dtype=np.int64)
    plastic = np.array([k is not None for k in unique])
    theta = np.array([defaults if k is None else k[3] for k in unique], dtype=np.float64)
    theta = theta.reshape(len(unique), len(names))
    tags = edge_tags(net, rule)
    if backend in ("scalar", "fast"):
        raise ValueError(
            f"rule {rule.name!r}: the {backend!r} backend runs the 5-argument rules only; use "
            "'compiled' or 'gym'"
        )
    run = _run_general_compiled if backend == "compiled" else _run_general_gym
    stats = run(net, episodes, rule, etas, decays, protocols, plastic, theta, tags)[row_of]
    return Evaluation(
        points, episodes.seeds,
        rewards=stats[..., R.TOTAL], phase1_rewards=stats[..., R.PHASE1],
        lengths=stats[..., R.LENGTH], phase1_lengths=stats[..., R.PHASE1_LENGTH],
        dw1_sum=stats[..., R.DW1], dw2_sum=stats[..., R.DW2],
    )  # fmt: skip


def _split_theta(rule, theta):
    """(theta without w_max, w_max per point, column of the reward-mean rate or -1)."""
    names = list(rule.params)
    iw = names.index("w_max")
    wmax = np.ascontiguousarray(theta[:, iw])
    beta = -1 if rule.reward_beta is None else names.index(rule.reward_beta)
    return np.ascontiguousarray(theta), wmax, beta


def _run_general_compiled(net, episodes, rule, etas, decays, protocols, plastic, theta, tags):
    from .rollout_rules import rollout_points_general, update_block_for

    spec = episodes.spec
    plan = prepare_matvec(net.n_neurons, net.post, net.pre)
    w0 = np.ascontiguousarray(net.weight.astype(np.float32)[plan.edge_order])
    plan_tags = np.ascontiguousarray(tags[plan.edge_order])
    states0, obs0 = episodes.starts
    params1, params2, switch = episodes.physics
    stats = np.zeros((etas.size, len(episodes.seeds), R.N_STATS))
    theta, wmax, beta = _split_theta(rule, theta)
    prog = prepare_lanes(plan)
    act_low, act_high = spec.bounds_arrays
    update = update_block_for(rule.kernel, len(rule.params))
    rollout_points_general(
        update, rule.reads_sums, spec.code, prog.meta, prog.ops, prog.edges, w0,
        net.inputs.astype(np.int64), net.outputs.astype(np.int64), net.thinking_steps, etas,
        decays, protocols, plastic, theta, wmax, beta, modulatory_neuron(net), plan_tags,
        states0, obs0, params1, params2, switch, spec.max_steps, act_low, act_high, stats,
    )  # fmt: skip
    return stats


def _run_general_gym(net, episodes, rule, etas, decays, protocols, plastic, theta, tags):
    from .oracle import rollout_gym_general

    env = make_env(episodes.task, episodes.variant, episodes.switch_step)
    stats = np.zeros((etas.size, len(episodes.seeds), R.N_STATS))
    try:
        for i in range(etas.size):
            for s, seed in enumerate(episodes.seeds):
                stats[i, s] = rollout_gym_general(
                    net, env, rule, etas[i], decays[i], protocols[i], theta[i], seed,
                    plastic[i], tags
                )  # fmt: skip
    finally:
        env.close()
    return stats


def _run_compiled(net, episodes, etas, decays, protocols, plastic, form="lanes", rows=None):
    """form: "lanes" (the lockstep kernel), "scalar" (one episode at a time) or "fast"
    (the lockstep kernel on the fast form, ``controller.fast``); rows: bool[N], the
    neurons to compute (``restrict_plan``); None: all."""
    spec = episodes.spec
    if form == "fast":
        prog = prepare_fast(net.n_neurons, net.post, net.pre, rows)
        edge_order, network = prog.edge_order, (prog.meta, prog.ops, prog.edges)
    else:
        plan = prepare_matvec(net.n_neurons, net.post, net.pre)
        if rows is not None:
            plan = restrict_plan(plan, rows)
        edge_order = plan.edge_order
        if form == "lanes":
            prog = prepare_lanes(plan, rows)
            network = (prog.meta, prog.ops, prog.edges)
        else:
            network = (plan,)
    w0 = np.ascontiguousarray(net.weight.astype(np.float32)[edge_order])
    states0, obs0 = episodes.starts
    params1, params2, switch = episodes.physics
    stats = np.zeros((etas.size, len(episodes.seeds), R.N_STATS))
    rule = get_rule(episodes.rule).kernel
    if rule is hebbian_decay:
        rule = None  # the published rule compiled in, so the kernel is cached on disk
    act_low, act_high = spec.bounds_arrays
    args = (
        rule, spec.code, *network, w0, net.inputs.astype(np.int64),
        net.outputs.astype(np.int64), net.thinking_steps, etas, decays, protocols, plastic,
        states0, obs0, params1, params2, switch, spec.max_steps, act_low, act_high, stats,
    )  # fmt: skip
    if form == "scalar":
        R.rollout_points_scalar(*args)
    else:
        R.rollout_points(*args, form == "fast")
    return stats


def _run_scalar(net, episodes, etas, decays, protocols, plastic, rows=None):
    return _run_compiled(net, episodes, etas, decays, protocols, plastic, "scalar", rows)


def fast_form(net: Network) -> str:
    """The form the fast backend runs ``net`` on: "fast" (``controller.fast``), or "lanes",
    the exact kernels, where the reference's sum is already sequential (N >= 256 and
    E < 16 N, ``uses_sequential_sum``: the Acrobot networks). There the exact kernels sum
    row by row as the fast form does, and they are faster than it (their tanh by ranges
    is cheap on the rows tiny or saturated in every lane, their Hebbian trace is grouped
    four iterations at a time; measured: benchmarks/bench_fast.py), so the fast backend
    gives the exact bits there. The fast form pays where the exact one emulates
    OpenBLAS's ``sgemv_t`` (its reduction trees and chains kept apart)."""
    return "lanes" if uses_sequential_sum(net.n_neurons, net.n_edges) else "fast"


# The fast backend's revision, bumped whenever its results change (they are not the
# reference's bits, so nothing else pins them): a fast sweep's settings and a fast campaign
# run's parameters carry it (``backend_identity``), so one resumed across such a change is
# refused as another dataset or run instead of mixing old and new results.
# 1: the fast form everywhere (until December 25, 2026); 2: ``fast_form``.
FAST_REVISION = 2


def backend_identity(backend: str) -> dict:
    """What a sweep's settings or a campaign run's parameters record of ``backend``:
    nothing for the default (so existing fingerprints and run contexts stay theirs),
    else its name, and for the fast backend its revision."""
    if backend == "compiled":
        return {}
    return {"backend": backend} | ({"fast_revision": FAST_REVISION} if backend == "fast" else {})


def _run_fast(net, episodes, etas, decays, protocols, plastic, rows=None):
    form = fast_form(net)
    return _run_compiled(net, episodes, etas, decays, protocols, plastic, form, rows)


def _run_gym(net, episodes, etas, decays, protocols, plastic) -> np.ndarray:
    from .oracle import rollout_gym

    env = make_env(episodes.task, episodes.variant, episodes.switch_step)
    stats = np.zeros((etas.size, len(episodes.seeds), R.N_STATS))
    try:
        for i in range(etas.size):
            eta = etas[i] if plastic[i] else 0.0
            for s, seed in enumerate(episodes.seeds):
                stats[i, s] = rollout_gym(
                    net, env, eta, decays[i], protocols[i], seed, episodes.rule
                )
    finally:
        env.close()
    return stats


# "compiled": the lockstep kernel; "scalar": the plain one-episode-at-a-time kernel it is
# tested against; "gym": real gymnasium environments and the NumPy controller (the oracle);
# "fast": opt-in, the lockstep kernel on the fast form (``controller.fast``): faster, not
# the reference's bits (its agreement with "compiled": benchmarks/bench_fast.py), or on
# the exact one where that is faster (``fast_form``)
BACKENDS = {"compiled": _run_compiled, "scalar": _run_scalar, "gym": _run_gym, "fast": _run_fast}
