"""The evaluator against the published reference's episodes and against the gym oracle."""

import numpy as np
import pytest
from golden import load_golden
from morphoplast._jit import njit
from morphoplast.development import Genome, grow_network
from morphoplast.development.network import Network
from morphoplast.evaluation.controller import LANES, lanes_hebbian_update, rows_reaching
from morphoplast.evaluation.evaluator import Episodes, Points, evaluate, task_fitness
from morphoplast.evo.fitness import FitnessTask, network_fitness
from morphoplast.plasticity.rules import OFF_ON, hebbian_decay_numpy


def _frozen_mismatches(name, task, dims):
    records = [r for r in load_golden(name) if r.get("pool_rewards")]
    bad = {}
    for r in records:
        net = Network.from_record(r, *dims)
        ev = evaluate(net, Episodes(task, seeds=r["pool_eval_seeds"]), Points.one())
        diff = int((ev.rewards[0] != np.array(r["pool_rewards"])).sum())
        if diff:
            bad[r["network_id"]] = diff
    return len(records), bad


def test_frozen_cartpole_rewards_equal_the_reference_episode_by_episode():
    n, bad = _frozen_mismatches("cartpole_networks", "cartpole", (4, 2))
    assert n == 400
    assert bad == {}


def test_frozen_acrobot_rewards_equal_the_reference_episode_by_episode():
    n, bad = _frozen_mismatches("acrobot_networks", "acrobot", (6, 3))
    assert n > 0
    assert bad == {}


def test_plastic_episodes_match_the_reference():
    """>= 99% of episodes identical, every (network, point) mean within 1%, and the
    weight-change statistic equal to float32 rounding."""
    total = same = 0
    for r in load_golden("cartpole_plastic"):
        net = grow_network(Genome.from_dict(r["genome"]), 4, 2)
        pts = r["points"]
        points = Points([p["eta"] for p in pts], [p["decay"] for p in pts], 0)
        ev = evaluate(net, Episodes("cartpole", seeds=pts[0]["seeds"]), points)
        for i, p in enumerate(pts):
            want = np.array(p["rewards"])
            total += want.size
            same += int((ev.rewards[i] == want).sum())
            assert ev.rewards[i].mean() == pytest.approx(want.mean(), rel=0.01)
            if p.get("mean_abs_dw") is not None:
                assert ev.mean_abs_dw[i].mean() == pytest.approx(p["mean_abs_dw"], rel=1e-5)
    assert total == 80 * 6 * 20
    assert same / total >= 0.99


NONSTATIONARY_FIELDS = (
    "baseline_total_reward",
    "plastic_total_reward",
    "plastic_phase1_reward",
    "plastic_phase2_reward",
)


def nonstationary_agreement(rows_by_network):
    """How many golden non-stationary rows are reproduced to 1e-9 (rewards), and the
    relative errors of the phase weight-change statistics over those rows. (Equal reward
    means do not prove equal trajectories: a 500-step episode that drifted elsewhere has
    the same reward and other weight changes, hence a few larger errors.)"""
    networks = {r["network_id"]: r for r in load_golden("cartpole_networks")}
    same = total = 0
    dw_errors = []
    for network_id, rows in rows_by_network.items():
        net = Network.from_record(networks[network_id], 4, 2)
        groups = {}
        for row in rows:
            groups.setdefault((row["variant"], row["switch_step"]), []).append(row)
        for (variant, switch), group in groups.items():
            # point 0 is the baseline (frozen), then the group's points
            points = Points(
                [0.0] + [g["eta"] for g in group],
                [0.0] + [g["decay"] for g in group],
                [0] + [OFF_ON if g["protocol"] == "off_on" else 0 for g in group],
            )
            episodes = Episodes(
                "cartpole", seeds=group[0]["seeds"], variant=variant, switch_step=switch
            )
            ev = evaluate(net, episodes, points)
            base = ev.rewards[0].mean()
            for i, g in enumerate(group, start=1):
                got = (
                    base,
                    ev.rewards[i].mean(),
                    ev.phase1_rewards[i].mean(),
                    ev.phase2_rewards[i].mean(),
                )
                want = tuple(g[f] for f in NONSTATIONARY_FIELDS)
                total += 1
                if not all(abs(a - b) <= 1e-9 for a, b in zip(got, want, strict=True)):
                    continue
                same += 1
                for key, stat in (
                    ("phase1_mean_abs_dw", ev.phase1_mean_abs_dw),
                    ("phase2_mean_abs_dw", ev.phase2_mean_abs_dw),
                ):
                    if g[key]:
                        dw_errors.append(abs(stat[i].mean() / g[key] - 1))
    return same, total, np.array(dw_errors)


def _nonstationary_sample(every: int):
    rows_by_network = {}
    for r in load_golden("cartpole_nonstationary"):
        rows_by_network.setdefault(r["network_id"], []).append(r)
    ids = sorted(rows_by_network)[::every]
    return {k: rows_by_network[k] for k in ids}


def test_nonstationary_and_off_on_rows_match_the_reference():
    """A fixed sample of one network in 6 (all variants, protocols and points of each);
    ``python -m pytest tests/test_evaluator.py --full-golden`` checks all 29,920 rows."""
    same, total, dw_errors = nonstationary_agreement(_nonstationary_sample(6))
    assert total >= 4000
    assert same / total >= 0.99
    assert dw_errors.size > 0
    assert np.mean(dw_errors < 1e-5) >= 0.99
    assert dw_errors.max() < 0.05


@pytest.mark.full_golden
def test_every_nonstationary_row_matches_the_reference():
    same, total, dw_errors = nonstationary_agreement(_nonstationary_sample(1))
    assert total == 29_920
    assert same / total >= 0.99
    assert dw_errors.size > 0
    assert np.mean(dw_errors < 1e-5) >= 0.99
    assert dw_errors.max() < 0.05


def test_ga_individuals_evaluate_to_the_reference_fitness():
    """Through the GA's own fitness function (rewards only: the part of the network that
    reaches the outputs) and through the full evaluation."""
    for r in load_golden("ga_individuals"):
        task = "cartpole" if r["task"] == "cartpole" else "acrobot"
        dims = (4, 2) if task == "cartpole" else (6, 3)
        net = grow_network(Genome.from_dict(r["genome"]), *dims)
        switch = r["switch"] or {}
        fitness_task = FitnessTask(
            task, tuple(r["seeds"]), switch.get("variant"), switch.get("switch_step")
        )
        ga = network_fitness(fitness_task, net, r["eta"], r["decay"])["fitness"]
        assert ga == pytest.approx(r["ref_fitness"], abs=1e-9), r["run_seed"]
        ev = evaluate(net, fitness_task.episodes(), Points.one(r["eta"], r["decay"]))
        assert ev.fitness(task)[0] == ga


def test_a_network_met_again_is_not_evaluated_again(monkeypatch):
    """The fitness memo: the same network (developed anew from the same genome) at the same
    point gives the same result without an evaluation; another weight bit, another point or
    another task is evaluated."""
    import morphoplast.evo.fitness as F

    r = load_golden("ga_individuals")[0]
    genome = Genome.from_dict(r["genome"])
    dims = (4, 2) if r["task"] == "cartpole" else (6, 3)
    task = FitnessTask("cartpole" if r["task"] == "cartpole" else "acrobot", tuple(r["seeds"]))
    calls = []
    evaluated = F._evaluated_fitness
    monkeypatch.setattr(F, "_memo", type(F._memo)())
    monkeypatch.setattr(F, "_evaluated_fitness", lambda *a: calls.append(a) or evaluated(*a))
    first = F.network_fitness(task, grow_network(genome, *dims), r["eta"], r["decay"])
    again = F.network_fitness(task, grow_network(genome, *dims), r["eta"], r["decay"])
    assert again == first and len(calls) == 1
    again["fitness"] = -1.0  # a caller's copy: the memo keeps its own
    assert F.network_fitness(task, grow_network(genome, *dims), r["eta"], r["decay"]) == first
    net = grow_network(genome, *dims)
    weight = net.weight.copy()
    weight[0] = np.nextafter(weight[0], np.inf)
    other = Network(**{f: getattr(net, f) for f in net.__dataclass_fields__} | {"weight": weight})
    F.network_fitness(task, other, r["eta"], r["decay"])
    F.network_fitness(task, net, r["eta"], np.nextafter(r["decay"], 1.0))
    F.network_fitness(FitnessTask(task.task, task.seeds[:2]), net, r["eta"], r["decay"])
    assert len(calls) == 4


def _rewards_only_cases():
    """Golden networks with a part that cannot reach the outputs, and plastic points of
    every kind (always-on, OFF->ON, a physics switch)."""
    cases = []
    for name, task, dims, variant in (
        ("cartpole_networks", "cartpole", (4, 2), "heavy_pole"),
        ("acrobot_networks", "acrobot", (6, 3), "link2_mass_2x"),
    ):
        records = [r for r in load_golden(name) if r["stratum"] != "weak"]
        for r in records[:: max(1, len(records) // 6)][:6]:
            cases.append((Network.from_record(r, *dims), task, variant))
    return cases


def test_rewards_only_evaluation_has_the_same_episodes():
    points = Points([0.0, -0.05, 0.02, -0.01], [0.0, 0.01, 0.0, 0.05], [0, 0, OFF_ON, 0])
    pruned = 0
    for net, task, variant in _rewards_only_cases():
        live = rows_reaching(net.n_neurons, net.post, net.pre, net.outputs)
        pruned += not live[net.post].all()
        for episodes in (
            Episodes(task, seeds=range(42, 50)),
            Episodes(task, seeds=range(42, 50), variant=variant, switch_step=60),
        ):
            full = evaluate(net, episodes, points)
            fast = evaluate(net, episodes, points, weight_changes=False)
            for field in ("rewards", "phase1_rewards", "lengths", "phase1_lengths"):
                assert np.array_equal(getattr(fast, field), getattr(full, field)), field
            assert np.isnan(fast.dw1_sum).all() and np.isnan(fast.dw2_sum).all()
            assert np.isfinite(full.dw1_sum).all() and (full.dw1_sum[1:] > 0).any()
    assert pruned >= 6  # the cases do leave parts out
    # a rule with named parameters runs the whole network, and leaves |dw| out too
    net, task, _ = _rewards_only_cases()[0]
    episodes = Episodes(task, seeds=range(42, 46), rule="abcd")
    full = evaluate(net, episodes, points)
    fast = evaluate(net, episodes, points, weight_changes=False)
    assert np.array_equal(fast.rewards, full.rewards) and np.isnan(fast.dw2_sum).all()


# -- compiled rollout == plain NumPy controller on real gymnasium ------------------------
ORACLE_CASES = [
    # (golden network index, task, variant, switch, eta, decay, protocol)
    (0, "cartpole", None, None, -0.02, 0.01, "always"),
    (5, "cartpole", "gravity_2x", 100, 0.05, 0.0, "always"),
    (7, "cartpole", "heavy_pole", 150, -0.1, 0.01, "off_on"),
    (3, "acrobot", "link2_mass_2x", None, 0.003, 0.05, "always"),
    (3, "acrobot", "link2_mass_2x", 30, -0.01, 0.0, "off_on"),
]
ORACLE_SEEDS = {
    "cartpole": (42, 43, 44),
    "acrobot": (42,),
}  # the NumPy oracle is slow on 400 neurons


@pytest.mark.parametrize("case", ORACLE_CASES, ids=lambda c: f"{c[1]}-{c[2]}-{c[6]}")
def test_compiled_rollout_equals_the_gymnasium_oracle(case):
    index, task, variant, switch, eta, decay, protocol = case
    name, dims = (
        ("cartpole_networks", (4, 2)) if task == "cartpole" else ("acrobot_networks", (6, 3))
    )
    competent = [r for r in load_golden(name) if r["stratum"] != "weak"]
    net = Network.from_record(competent[index], *dims)
    episodes = Episodes(task, seeds=ORACLE_SEEDS[task], variant=variant, switch_step=switch)
    points = Points.grid([0.0, eta], [decay], protocol)
    fast = evaluate(net, episodes, points)
    slow = evaluate(net, episodes, points, backend="gym")
    for field in ("rewards", "phase1_rewards", "lengths", "phase1_lengths"):
        assert (getattr(fast, field) == getattr(slow, field)).all(), field
    np.testing.assert_allclose(fast.dw1_sum, slow.dw1_sum, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(fast.dw2_sum, slow.dw2_sum, rtol=1e-5, atol=1e-12)


def test_off_on_episodes_resumed_from_phase_one_equal_the_plain_kernel():
    # OFF->ON episodes start from the frozen episodes' state at the end of phase 1 (the
    # frozen point's, or a run of phase 1 alone): every statistic as the plain kernel's,
    # which runs them from the reset; weak networks end in phase 1, strong ones run on
    def fields(ev):
        return [ev.rewards, ev.phase1_rewards, ev.lengths, ev.phase1_lengths, ev.dw1_sum,
                ev.dw2_sum]  # fmt: skip

    records = load_golden("cartpole_networks")
    weak = [r for r in records if r["stratum"] == "weak"][:2]
    strong = [r for r in records if r["stratum"] != "weak"][:3]
    episodes = Episodes("cartpole", seeds=range(42, 54), variant="heavy_pole", switch_step=40)
    mixed = Points([0.0, -0.05, 0.03, 0.02, -0.1], [0.0, 0.01, 0.0, 0.0, 0.01],
                   [OFF_ON, OFF_ON, OFF_ON, 0, OFF_ON])  # fmt: skip
    no_frozen = Points([-0.05, 0.03], [0.01, 0.0], [OFF_ON, OFF_ON])
    ended_in_phase1 = 0
    for record in weak + strong:
        net = Network.from_record(record, 4, 2)
        for points in (mixed, no_frozen):
            lanes = evaluate(net, episodes, points)
            plain = evaluate(net, episodes, points, backend="scalar")
            for got, want in zip(fields(lanes), fields(plain), strict=True):
                assert np.array_equal(got, want)
            ended_in_phase1 += int((lanes.lengths < 39).sum())
    assert ended_in_phase1 > 0


def test_frozen_points_are_computed_once_and_shared():
    net = Network.from_record(load_golden("cartpole_networks")[0], 4, 2)
    points = Points([0.0, 0.0, -0.01, 0.0], [0.0, 0.1, 0.01, 0.01], [0, 0, 0, OFF_ON])
    ev = evaluate(net, Episodes("cartpole", seeds=(42, 43)), points)
    assert (ev.rewards[0] == ev.rewards[1]).all() and (ev.rewards[0] == ev.rewards[3]).all()
    assert (ev.mean_abs_dw[[0, 1, 3]] == 0).all()


def test_networks_below_minimum_size_are_not_evaluated():
    rec = next(r for r in load_golden("ga_individuals") if r["n_neurons"] == 1)
    net = grow_network(Genome.from_dict(rec["genome"]), 6, 3)
    ev = evaluate(net, Episodes("acrobot"), Points.one(-0.001, 0.05))
    assert not ev.evaluated and ev.fitness("acrobot")[0] == 0.0


def test_task_fitness():
    assert task_fitness("cartpole", 250.0) == 0.5
    assert task_fitness("acrobot", -78.85) == pytest.approx(0.8423)
    assert task_fitness("acrobot", -500.0) == 0.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"task": "walker"}, "unknown task"),
        ({"task": "cartpole", "variant": "moon_gravity"}, "unknown variant"),
        ({"task": "acrobot", "variant": "heavy_pole"}, "unknown variant"),
        ({"task": "cartpole", "seeds": ()}, "seeds"),
        ({"task": "cartpole", "rule": "magic"}, "unknown plasticity rule"),
    ],
)
def test_bad_episode_settings_fail_early(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Episodes(**kwargs)


def test_bad_points():
    with pytest.raises(ValueError, match="unknown protocol"):
        Points.grid([0.1], [0.0], "sometimes")
    with pytest.raises(ValueError, match="finite"):
        Points.grid([float("nan")], [0.0])


def test_unknown_backend_is_named():
    net = Network.from_record(load_golden("cartpole_networks")[0], 4, 2)
    with pytest.raises(ValueError, match="unknown backend 'gpu'"):
        evaluate(net, Episodes("cartpole", seeds=(42,)), Points.one(), backend="gpu")


@njit(cache=True)
def _hebbian_update(p, h, w, absd, n_rows, decay, eta):
    lanes_hebbian_update(p, h, w, absd, n_rows, decay, eta)


def test_hebbian_update_kernel_equals_the_published_rule_in_numpy():
    """``lanes_hebbian_update`` (the update of every all-on block) gives, bit for bit, the
    published rule of plain float32 NumPy per lane, then w + delta and |delta|, on values
    of every magnitude: subnormal, signed zeros, large."""
    rng = np.random.default_rng(41)
    n = 97
    magnitude = 2.0 ** rng.integers(-140, 8, size=(2, n, LANES))
    p, h = (rng.choice([-1.0, 1.0], (n, LANES)) * m for m in magnitude)
    p, h = p.astype(np.float32), h.astype(np.float32)
    p[0, :4], h[1, :4] = [0.0, -0.0, 0.0, -0.0], [-0.0, 0.0, 0.0, -0.0]
    w = rng.normal(0, 1, (n, LANES)).astype(np.float32)
    eta = rng.choice([-0.2, -0.01, 0.0, 1e-3, 0.05], LANES)
    lam = rng.choice([0.0, 0.01, 0.5, 1.0], LANES)
    p_new = np.stack(
        [hebbian_decay_numpy(p[:, j], h[:, j], None, eta[j], lam[j]) for j in range(LANES)], 1
    )
    delta = p_new - p
    got_p, got_w, got_abs = p.ravel().copy(), w.ravel().copy(), np.empty(n * LANES, np.float32)
    factors = np.concatenate([np.float32(1.0 - lam), np.float32(eta)]).astype(np.float32)
    _hebbian_update(got_p, h.ravel(), got_w, got_abs, n, factors[:LANES], factors[LANES:])
    for got, want in ((got_p, p_new), (got_w, w + delta), (got_abs, np.abs(delta))):
        assert np.array_equal(got.view(np.uint32), want.ravel().view(np.uint32))
