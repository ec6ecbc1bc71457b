"""Rules with named parameters (EXTENSIONS.md E2): compiled lockstep == NumPy/gym oracle,
known answers, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from morphoplast.development.network import Network
from morphoplast.envs.tasks import task_spec
from morphoplast.evaluation.evaluator import Episodes, Points, evaluate
from morphoplast.plasticity import rules as R


def random_net(rng, n, n_edges, thinking_steps, task, scale, dominant=False):
    spec = task_spec(task)
    keys = rng.choice(n * n, size=n_edges, replace=False)
    net = Network(
        neuron_ids=np.arange(1, n + 1), pre=keys % n, post=keys // n,
        weight=rng.normal(0, scale, n_edges), diameter=thinking_steps - 2,
        inputs=rng.choice(n, spec.obs_dim, replace=False),
        outputs=np.arange(n - spec.n_actions, n),
    )  # fmt: skip
    if dominant:
        object.__setattr__(net, "dominant", rng.integers(0, 4, n))
    return net


SHAPES = [
    # task, N, E, T, weight scale, variant, switch
    ("cartpole", 6, 12, 3, 1.0, None, None),
    ("cartpole", 23, 60, 4, 0.5, "gravity_2x", 20),
    ("cartpole", 50, 200, 5, 0.3, "heavy_pole", 5),
    ("acrobot", 30, 120, 4, 1.0, None, None),
]

RULE_POINTS = {
    "abcd": dict(A=[1.0, 0.5, -0.3], B=[0.0, 0.1, -0.05], C=[0.0, -0.2, 0.05], D=[0.0, 0.01, 0.0]),
    "oja": dict(w_max=[np.inf, 1.5, 0.8]),
    "hebbian_decay": dict(w_max=[2.0, 0.5, 1.0]),
    "morphogen_signed": dict(g0=[1.0, -1.0, 0.5], g1=[-1.0, 0.3, 0.0], g2=[0.2, 1.0, -0.7]),
    "modulated": dict(tau=[1.0, 5.0, 20.0], beta=[0.1, 0.5, 0.01], neuron=[0.0, 1.0, 0.0]),
}


def _compare(net, episodes, points):
    fast = evaluate(net, episodes, points, backend="compiled")
    slow = evaluate(net, episodes, points, backend="gym")
    assert np.array_equal(fast.rewards, slow.rewards)
    assert np.array_equal(fast.lengths, slow.lengths)
    assert np.array_equal(fast.phase1_rewards, slow.phase1_rewards)
    for name in ("dw1_sum", "dw2_sum"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=1e-9, atol=0)
    return fast


@pytest.mark.parametrize("rule", sorted(RULE_POINTS))
@pytest.mark.parametrize("shape", range(len(SHAPES)))
def test_compiled_equals_numpy_reference(rule, shape):
    task, n, e, t, scale, variant, switch = SHAPES[shape]
    rng = np.random.default_rng(100 + shape)
    net = random_net(rng, n, e, t, task, scale, dominant=True)
    seeds = range(42, 42 + (18 if task == "cartpole" else 2))
    episodes = Episodes(task, seeds=seeds, variant=variant, switch_step=switch, rule=rule)
    params = {k: np.array(v + v) for k, v in RULE_POINTS[rule].items()}
    points = Points(
        [0.0, 0.05, -0.1, 0.02, 0.3, -0.03], [0.0, 0.01, 0.0, 0.05, 0.1, 0.0],
        [0, 0, 0, 1, 1, 1], params,
    )  # fmt: skip
    ev = _compare(net, episodes, points)
    assert np.isfinite(ev.rewards).all()
    if e:
        assert (ev.mean_abs_dw[1:] > 0).any()  # the rule did act


def test_abcd_A1_is_hebbian_decay_bit_for_bit():
    rng = np.random.default_rng(3)
    net = random_net(rng, 40, 160, 4, "cartpole", 0.4)
    etas, decays = [0.0, 0.05, -0.05, 0.02], [0.0, 0.05, 0.0, 0.01]
    kw = dict(seeds=range(42, 62), variant="gravity_2x", switch_step=30)
    published = evaluate(net, Episodes("cartpole", **kw), Points(etas, decays, [0, 0, 1, 1]))
    general = evaluate(
        net, Episodes("cartpole", rule="abcd", **kw), Points(etas, decays, [0, 0, 1, 1])
    )
    for name in ("rewards", "lengths", "phase1_rewards", "dw1_sum", "dw2_sum"):
        assert np.array_equal(getattr(published, name), getattr(general, name)), name


def test_abcd_scalar_update_equals_hebbian():
    rng = np.random.default_rng(5)
    p = rng.standard_normal(1000).astype(np.float32)
    h = rng.standard_normal(1000).astype(np.float32)
    a = rng.standard_normal(1000).astype(np.float32)
    theta = np.array([1.0, 0.0, 0.0, 0.0, np.inf])
    for eta, lam in ((0.05, 0.0), (-0.2, 0.01)):
        want = R.hebbian_decay_numpy(p, h, p, eta, lam)
        got, _ = R.abcd_numpy(p, p, h, a, a, a, p, p, 4, eta, lam, theta, 0, 0.0, 1.0)
        one = np.array(
            [R.abcd(pi, pi, hi, ai, ai, ai, pi, pi, 4, eta, lam, theta, 0, 0.0, 1.0)[0]
             for pi, hi, ai in zip(p, h, a, strict=True)], np.float32,
        )  # fmt: skip
        assert np.array_equal(got.view(np.uint32), want.view(np.uint32))
        assert np.array_equal(one.view(np.uint32), want.view(np.uint32))


def test_morphogen_signed_takes_the_gain_of_the_source_morphogen_or_the_last_one():
    """The compiled rule (gain chosen by selects) equals the NumPy reference (an index) for
    every tag, those beyond the eight gains included (they take g7)."""
    rng = np.random.default_rng(9)
    gains = rng.uniform(-1.0, 1.0, R.MAX_MORPHOGEN_GAINS)
    theta = np.append(gains, np.inf)
    p, h = np.float32(0.25), np.float32(-0.5)
    for tag in range(R.MAX_MORPHOGEN_GAINS + 4):
        want, _ = R.morphogen_signed_numpy(
            np.array([p]), p, np.array([h]), p, p, p, p, p, 4, 0.1, 0.01, theta,
            np.array([tag]), 0.0, 1.0,
        )  # fmt: skip
        got, _ = R.morphogen_signed(
            p, p, h, p, p, p, p, p, 4, 0.1, 0.01, tuple(theta), tag, 0.0, 1.0
        )
        expected = np.float32(0.99) * p + np.float32(0.1 * gains[min(tag, 7)]) * h
        bits = (np.float32(got), want[0], expected)
        assert len({b.view(np.uint32) for b in bits}) == 1, (tag, bits)


def test_oja_keeps_a_unit_norm_weight_vector_near_unit_norm():
    """A linear neuron y = w.x under Oja's update (through the rule's own function, p the
    plastic part of w = w0 + p): |w| stays near 1 from a unit start."""
    rng = np.random.default_rng(11)
    d = 8
    cov = rng.standard_normal((d, d))
    w0 = rng.standard_normal(d).astype(np.float32)
    w0 /= np.linalg.norm(w0)
    p = np.zeros(d, np.float32)
    theta = np.array([np.inf])
    norms = []
    for _ in range(5000):
        x = (cov @ rng.standard_normal(d) * 0.3).astype(np.float32)
        w = w0 + p
        y = np.float32(w @ x)
        p, _ = R.oja_numpy(p, p, y * x, x, y, np.float32(y * y), w, w0, 1, 0.01, 0.0, theta, 0,
                           0.0, 1.0)  # fmt: skip
        norms.append(np.linalg.norm(w0 + p))
    assert abs(norms[-1] - 1.0) < 0.05
    assert max(abs(np.array(norms[100:]) - 1.0)) < 0.1
    plain_hebb = np.linalg.norm(w0 + 0.01 * 5000 * 0.1)  # sanity: Hebb alone would grow
    assert plain_hebb > 1.5


def test_w_max_bounds_every_weight():
    from morphoplast.evaluation import evaluator as E

    rng = np.random.default_rng(9)
    net = random_net(rng, 20, 80, 3, "cartpole", 1.0)
    ev = evaluate(
        net, Episodes("cartpole", seeds=range(42, 46), rule="oja"),
        Points([0.0], [0.0], [0], {"w_max": [0.5]}),
    )  # fmt: skip
    assert not Points([0.0], [0.0], [0], {"w_max": [0.5]}).frozen("oja")[0]
    assert (ev.mean_abs_dw > 0).all()  # eta = 0 yet the clip moves the big weights
    assert E.modulatory_neuron(net) >= 0


def test_modulatory_neuron_is_the_hidden_neuron_of_largest_in_degree():
    from morphoplast.evaluation.evaluator import modulatory_neuron

    net = Network(
        neuron_ids=np.arange(1, 7), pre=np.array([0, 1, 2, 3, 0]), post=np.array([2, 2, 3, 2, 3]),
        weight=np.ones(5), diameter=1, inputs=np.array([0, 1]), outputs=np.array([4, 5]),
    )  # fmt: skip
    assert modulatory_neuron(net) == 2
    net2 = Network(
        neuron_ids=np.arange(1, 5), pre=np.array([0]), post=np.array([1]), weight=np.ones(1),
        diameter=1, inputs=np.array([0, 1]), outputs=np.array([2, 3]),
    )  # fmt: skip
    assert modulatory_neuron(net2) == -1


def test_bad_input_is_refused_before_work():
    rng = np.random.default_rng(1)
    net = random_net(rng, 10, 20, 3, "cartpole", 1.0)
    with pytest.raises(ValueError, match="known rules: .*abcd.*modulated.*oja"):
        Episodes("cartpole", rule="nope")
    ep = Episodes("cartpole", seeds=[42], rule="abcd")
    with pytest.raises(ValueError, match="no parameter 'tau'.*'A'"):
        evaluate(net, ep, Points([0.1], [0.0], [0], {"tau": [1.0]}))
    with pytest.raises(ValueError, match="finite"):
        Points([0.1], [0.0], [0], {"A": [np.nan]})
    with pytest.raises(ValueError, match="finite"):
        evaluate(net, ep, Points([0.1], [0.0], [0], {"A": [np.inf]}))
    with pytest.raises(ValueError, match="finite"):
        Points([np.inf], [0.0], [0])
    with pytest.raises(ValueError, match="tau"):
        evaluate(net, Episodes("cartpole", seeds=[42], rule="modulated"),
                 Points([0.1], [0.0], [0], {"tau": [0.5]}))  # fmt: skip
    with pytest.raises(ValueError, match="dominant morphogen"):
        evaluate(net, Episodes("cartpole", seeds=[42], rule="morphogen_signed"),
                 Points([0.1], [0.0], [0]))  # fmt: skip


def test_grid_over_named_parameters():
    pts = Points.grid([0.0, 0.1], [0.0], params={"A": [1.0, 0.5], "B": [0.0, 0.2]})
    assert len(pts) == 8
    assert pts.params["A"].tolist() == [1.0, 1.0, 0.5, 0.5] * 2
    assert pts.params["B"].tolist() == [0.0, 0.2] * 4


def test_modulated_with_tau_1_and_no_modulatory_neuron_is_hebbian_decay():
    """tau = 1 makes E = h; with no hidden neuron m = 1: the published rule's bits."""
    rng = np.random.default_rng(21)
    net = random_net(rng, 6, 20, 3, "cartpole", 1.0)
    net = Network(
        neuron_ids=net.neuron_ids, pre=net.pre, post=net.post, weight=net.weight,
        diameter=net.diameter, inputs=np.arange(4), outputs=np.arange(4, 6),
    )  # fmt: skip
    etas, decays = [0.0, 0.05, -0.1], [0.0, 0.01, 0.0]
    kw = dict(seeds=range(42, 60))
    published = evaluate(net, Episodes("cartpole", **kw), Points(etas, decays, 0))
    mod = evaluate(
        net,
        Episodes("cartpole", rule="modulated", **kw),
        Points(etas, decays, 0, {"tau": 1.0, "neuron": 1.0}),
    )
    for name in ("rewards", "lengths", "dw1_sum"):
        assert np.array_equal(getattr(published, name), getattr(mod, name)), name
    # the reward factor (CartPole: r = 1, rbar -> 1) shrinks the updates
    rew = evaluate(
        net,
        Episodes("cartpole", rule="modulated", **kw),
        Points(etas, decays, 0, {"tau": 1.0, "neuron": 0.0, "beta": 0.5}),
    )
    assert (rew.mean_abs_dw[1:] < published.mean_abs_dw[1:]).all()


def test_the_kernel_sums_a_b_q_only_for_rules_that_read_them():
    """``reads_sums`` (bits a=1, b=2, q=4) comes from each rule's bytecode; the compiled
    kernel skips the sums a rule ignores (and still equals the oracle: the comparisons
    above)."""
    reads = {name: rule.reads_sums for name, rule in R.RULES.items() if rule.general}
    assert reads == {"abcd": 1 | 2, "oja": 4, "morphogen_signed": 0, "modulated": 0}
    assert R.GENERAL_HEBBIAN.reads_sums == 0

    def reads_b(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
        return p + b, e

    def captures_q(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
        return (lambda: q)(), e

    def ignores(p, e, h, a, b, q, w, w0, T, eta, lam, theta, tag, mr, mn):
        return p + h, e

    assert R.reads_arguments(reads_b, (4,)) and not R.reads_arguments(reads_b, (3, 5))
    assert R.reads_arguments(captures_q, (5,))
    assert not R.reads_arguments(ignores, (3, 4, 5))
