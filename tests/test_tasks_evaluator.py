"""The compiled evaluator on the new tasks equals the gymnasium path (EXTENSIONS.md E1),
and the registry's bad-input errors.

For random developed networks on every new twin task: frozen and plastic points, the
always and OFF->ON protocols, with and without a physics switch, the lockstep kernel,
the scalar kernel and the NumPy controller on real gymnasium give the same episodes
(rewards, phase-1 rewards, lengths; weight changes to float32 rounding).
"""

import numpy as np
import pytest
from morphoplast.development import grow_network
from morphoplast.development.genome import random_genome
from morphoplast.envs import TASKS, load_tasks, make_env, task_spec
from morphoplast.evaluation.evaluator import (
    Episodes,
    Points,
    check_network_fits,
    evaluate,
    task_fitness,
)
from morphoplast.evaluation.oracle import action_decoder, task_dims
from morphoplast.plasticity.rules import OFF_ON

NEW_TWINS = ("mountaincar", "mountaincar_continuous", "pendulum")


def random_networks(task, count, first_seed=500, size=10, seeds=None):
    spec = TASKS[task]
    nets = []
    for seed in seeds or range(first_seed, first_seed + 400):
        net = grow_network(random_genome(seed, size, size), spec.obs_dim, spec.n_actions)
        driven = _reaches(net, net.inputs, net.outputs)  # the observation moves the action
        if net.n_neurons >= spec.min_neurons and net.n_edges >= 5 and driven:
            nets.append(net)
            if len(nets) == count:
                break
    return nets


def _reaches(net, sources, targets) -> bool:
    seen, frontier = set(sources.tolist()), list(sources.tolist())
    while frontier:
        node = frontier.pop()
        for nxt in net.post[net.pre == node].tolist():
            if nxt not in seen:
                seen.add(nxt)
                frontier.append(nxt)
    return set(targets.tolist()) <= seen


def scaled(net, factor):
    """The same network with weights scaled (random networks saturate; smaller weights
    give actions that vary from step to step)."""
    from dataclasses import replace

    return replace(net, weight=net.weight * factor)


POINTS = Points(
    [0.0, -0.03, 0.05, -0.1, 0.02],
    [0.0, 0.01, 0.0, 0.01, 0.0],
    [0, 0, 0, OFF_ON, OFF_ON],
)


@pytest.mark.parametrize("task", NEW_TWINS)
def test_compiled_evaluator_equals_the_gymnasium_path(task):
    spec = TASKS[task]
    variant = sorted(spec.variants)[0]
    seeds = (42, 43) if task != "mountaincar_continuous" else (42,)
    cases = [(None, None), (variant, None), (variant, 30)]
    distinct_rewards = set()
    # genome 571 reaches MountainCar's goal (every other random one here gets -200)
    nets = random_networks(task, 3, seeds=[571, 500, 501] if task == "mountaincar" else None)
    for i, net in enumerate(nets):
        net = scaled(net, (1.0, 0.3, 0.1)[i])
        for variant_i, switch in cases:
            episodes = Episodes(task, seeds=seeds, variant=variant_i, switch_step=switch)
            fast = evaluate(net, episodes, POINTS)
            scalar = evaluate(net, episodes, POINTS, backend="scalar")
            slow = evaluate(net, episodes, POINTS, backend="gym")
            for field in ("rewards", "phase1_rewards", "lengths", "phase1_lengths"):
                got = getattr(fast, field)
                assert np.array_equal(got, getattr(slow, field)), (task, i, variant_i, field)
                assert np.array_equal(got, getattr(scalar, field)), (task, i, variant_i, field)
            np.testing.assert_allclose(fast.dw1_sum, slow.dw1_sum, rtol=1e-5, atol=1e-12)
            np.testing.assert_allclose(fast.dw2_sum, slow.dw2_sum, rtol=1e-5, atol=1e-12)
            distinct_rewards.update(np.round(fast.rewards.ravel(), 6).tolist())
    assert len(distinct_rewards) >= 3  # the networks did different things


def test_box_readout_is_the_e1_formula():
    env = make_env("pendulum")
    decode = action_decoder(env.action_space)
    out = np.array([-1.0, -0.5, 0.0, 0.3, 1.0], dtype=np.float32)
    for x in out:
        a = decode(np.array([x], dtype=np.float32))
        assert a.dtype == np.float32 and a.shape == (1,)
        assert a[0] == np.float32(-2.0 + (np.float64(x) + 1.0) / 2.0 * 4.0)
    assert task_dims(env) == (3, 1)


def test_fitness_scaling():
    assert task_fitness("mountaincar", -200.0) == 0.0
    assert task_fitness("mountaincar", -110.0) == 1.0
    assert task_fitness("mountaincar", -155.0) == pytest.approx(0.5)
    assert task_fitness("mountaincar", -90.0) == 1.0  # clipped
    assert task_fitness("mountaincar_continuous", 45.0) == pytest.approx(0.5)
    assert task_fitness("mountaincar_continuous", -5.0) == 0.0
    assert task_fitness("pendulum", -400.0) == pytest.approx(0.75)
    assert task_fitness("pendulum", -2000.0) == 0.0
    assert task_fitness("lunarlander", 0.0) == pytest.approx(0.5)
    # the published formulas, bit for bit
    rewards = np.linspace(-500, 0, 1001)
    assert np.array_equal(
        task_fitness("acrobot", rewards), np.clip(1.0 + rewards / 500.0, 0.0, 1.0)
    )
    assert np.array_equal(task_fitness("cartpole", rewards + 500), (rewards + 500) / 500.0)


def test_strata_are_five_equal_bands():
    assert TASKS["mountaincar"].strata_bounds == (-182.0, -164.0, -146.0, -128.0)
    assert TASKS["pendulum"].strata_bounds == (-1280.0, -960.0, -640.0, -320.0)
    assert TASKS["mountaincar_continuous"].strata_bounds == pytest.approx((18, 36, 54, 72))
    assert TASKS["lunarlander"].strata_bounds == (-120.0, -40.0, 40.0, 120.0)
    assert TASKS["mountaincar"].stratum(-200) == "weak"
    assert TASKS["mountaincar"].stratum(-128) == "perfect"


def test_task_configuration_overrides(tmp_path):
    (tmp_path / "mountaincar.yaml").write_text(
        "strata_bounds: [-190, -170, -150, -120]\n"
        "fitness: {low: -200, high: -100}\n"
        "default_switch_step: 60\n"
        "variants: {force_third: {force: 0.0003333}}\n"
    )
    tasks = load_tasks(tmp_path)
    spec = tasks["mountaincar"]
    assert spec.strata_bounds == (-190.0, -170.0, -150.0, -120.0)
    assert spec.fitness(-150.0) == 0.5
    assert spec.default_switch_step == 60
    assert dict(spec.variants) == {"force_third": {"force": 0.0003333}}
    assert tasks["cartpole"] == TASKS["cartpole"]
    (tmp_path / "walker.yaml").write_text("strata_bounds: [1, 2, 3, 4]\n")
    with pytest.raises(ValueError, match=r"walker.yaml: no task 'walker'.*known tasks"):
        load_tasks(tmp_path)
    (tmp_path / "walker.yaml").unlink()
    (tmp_path / "pendulum.yaml").write_text("strata: [1, 2]\n")
    with pytest.raises(ValueError, match=r"pendulum.yaml: unknown task setting.*strata_bounds"):
        load_tasks(tmp_path)
    (tmp_path / "pendulum.yaml").write_text("strata_bounds: [3, 2, 1, 0]\n")
    with pytest.raises(ValueError, match=r"pendulum.yaml.*ascending"):
        load_tasks(tmp_path)


def test_unknown_task_lists_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown task 'walker'.*'lunarlander'.*'pendulum'"):
        Episodes("walker")
    with pytest.raises(ValueError, match="unknown task"):
        task_spec("MountainCar-v0")  # gymnasium ids are for make_env only


def test_a_variant_of_another_task_names_its_task():
    with pytest.raises(ValueError, match=r"'mass_2x' is a variant of task 'pendulum'"):
        Episodes("mountaincar", variant="mass_2x")
    with pytest.raises(ValueError, match=r"'gravity_1_5x' is a variant of task 'mountaincar'"):
        Episodes("cartpole", variant="gravity_1_5x")


def test_too_few_outputs_is_a_clear_error_and_zero_fitness_in_a_ga():
    net = random_networks("cartpole", 1)[0]  # 2 outputs
    with pytest.raises(ValueError, match=r"2 output neuron.*'mountaincar' needs 3.*Discrete\(3\)"):
        evaluate(net, Episodes("mountaincar", seeds=(1,)), Points.one())
    with pytest.raises(ValueError, match=r"needs 3"):
        check_network_fits(net, TASKS["mountaincar"])
    # a developed network too small for the action space is not evaluated: fitness 0
    tiny = next(
        n for s in range(2000) if (n := grow_network(random_genome(s, 3, 3), 8, 4)).n_neurons < 4
    )
    ev = evaluate(tiny, Episodes("lunarlander", seeds=(1,)), Points.one())
    assert not ev.evaluated and ev.fitness("lunarlander")[0] == 0.0
    with pytest.raises(ValueError, match=r"'lunarlander' needs 4 for its action space"):
        check_network_fits(tiny, TASKS["lunarlander"])
