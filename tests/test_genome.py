"""Genome: seeded sampling against the published pool, JSON, flat vector, validation."""

import json

import numpy as np
import pytest
from golden import load_golden
from hypothesis import given, settings
from hypothesis import strategies as st
from morphoplast.development import genome as G
from morphoplast.development.genome import Genome, GenomeError, decode, encode, random_genome
from morphoplast.development.variation import crossover, mutate


def test_sampling_reproduces_every_published_cartpole_genome():
    records = [r for r in load_golden("cartpole_networks") if "seed" in r]
    assert len(records) == 400
    for r in records:
        assert random_genome(r["seed"]).to_dict() == r["genome"], r["network_id"]


def test_published_seed_is_start_seed_plus_network_id():
    for r in load_golden("cartpole_networks")[:20]:
        assert r["seed"] == 3_000_000 + r["network_id"]


def test_a_different_seed_gives_a_different_genome():
    assert random_genome(3_000_000) != random_genome(3_000_001)


def test_json_round_trip_keeps_published_key_order():
    raw = load_golden("ga_individuals")[0]["genome"]
    g = Genome.from_dict(raw)
    assert list(g.to_dict()) == list(raw)
    assert G.loads(json.dumps(raw)) == g
    assert G.loads(json.dumps({"genome": raw, "eta": 0.1})) == g


def test_save_and_load(tmp_path):
    g = random_genome(7, size_x=12, size_y=9, num_morphogens=4)
    G.save(g, tmp_path / "g.json", eta=-0.01, decay=0.01)
    assert G.load(tmp_path / "g.json") == g
    assert json.loads((tmp_path / "g.json").read_text())["eta"] == -0.01


def test_development_seed_is_stable():
    """The md5-derived seed of spec section 1 for a fixed published genome."""
    g = Genome.from_dict(load_golden("cartpole_networks")[0]["genome"])
    assert g.development_seed() == 280675613278498050870492508436309552910


# -- flat vector -----------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    size_x=st.integers(10, 200),  # the encodable grid range (10, 40, 200)
    size_y=st.integers(10, 200),
    steps=st.integers(1, 500),
    n=st.integers(3, 6),
)
def test_decode_encode_round_trip(seed, size_x, size_y, steps, n):
    g = random_genome(seed, size_x=size_x, size_y=size_y, max_growth_steps=steps, num_morphogens=n)
    v = encode(g)
    assert v.shape == (G.vector_length(n),)
    assert ((v >= 0) & (v <= 1)).all()
    assert decode(v) == g


def test_grid_sizes_below_the_encodable_range_clamp_to_its_minimum():
    g = random_genome(0, size_x=9, size_y=10)
    assert decode(encode(g)).size_x == 10


def test_vector_length_is_54_for_three_morphogens():
    assert G.vector_length(3) == 54
    assert G.morphogens_for_length(54) == 3
    assert G.morphogens_for_length(G.vector_length(5)) == 5
    with pytest.raises(GenomeError, match="12 \\+ 11n"):
        decode(np.full(55, 0.5))


def test_decode_clamps_and_renormalises():
    v = encode(random_genome(1)) * 3.0 - 1.0  # push many genes outside [0, 1]
    v[0], v[1] = 5.0, -2.0
    g = decode(v)
    assert np.allclose(g.diffusion_patterns.sum(axis=(1, 2)), 1.0)
    assert g.max_growth_steps == 500 and g.size_x == 10  # clamped to 1 -> max, 0 -> min
    v = encode(random_genome(1))
    v[0] = 0.0
    assert decode(v).max_growth_steps == 1  # rounds to 0, clamped to [1, max]


def test_int_mapping_is_piecewise_linear():
    assert G._encode_int(200, 0, 200, 500) == pytest.approx(0.9)
    assert G._encode_int(350, 0, 200, 500) == pytest.approx(0.95)
    assert G._decode_int(0.45, 10, 40, 200) == 25
    assert G._decode_int(1.0 - 5e-6, 1, 3, 10) == 10


# -- validation ------------------------------------------------------------------------
def _raw():
    return json.loads(json.dumps(load_golden("cartpole_networks")[0]["genome"]))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("diffusion_rate"), "missing field.*diffusion_rate"),
        (lambda d: d.update(diffusion_rate=1.5), "'diffusion_rate': 1.5 is outside \\[0, 1\\]"),
        (lambda d: d.update(axon_connect_threshold=-0.1), "'axon_connect_threshold'"),
        (lambda d: d.update(size_x=0), "'size_x': 0 must be a positive integer"),
        (lambda d: d.update(max_axon_length=2.5), "'max_axon_length': 2.5 is not an integer"),
        (lambda d: d.update(max_growth_steps="200"), "'max_growth_steps'"),
        (lambda d: d.update(num_morphogens=2), "'num_morphogens': 2 must be >= 3"),
        (lambda d: d.update(num_morphogens=4), "'progenitor_secretion_rates': shape \\(3,\\)"),
        (lambda d: d.update(inhibition_matrix=[[0, 0], [0, 0]]), "'inhibition_matrix': shape"),
        (
            lambda d: d["diffusion_patterns"][1][2].__setitem__(0, 7.0),
            "'diffusion_patterns': entry \\(1, 2, 0\\) = 7.0",
        ),
        (lambda d: d.update(neuron_secretion_rates=["a", 0, 0]), "'neuron_secretion_rates'"),
        (lambda d: d.update(bogus=1), "unknown field.*bogus"),
        (lambda d: d.update(division_threshold=float("nan")), "'division_threshold'"),
    ],
)
def test_bad_genomes_name_the_field(change, message):
    raw = _raw()
    change(raw)
    with pytest.raises(GenomeError, match=message):
        Genome.from_dict(raw)


def test_malformed_json_is_a_genome_error():
    with pytest.raises(GenomeError, match="malformed JSON"):
        G.loads('{"size_x": 10,')
    with pytest.raises(GenomeError, match="JSON object"):
        G.loads("[1, 2, 3]")


def test_replace_validates():
    g = random_genome(3)
    with pytest.raises(GenomeError, match="'diffusion_rate'"):
        g.replace(diffusion_rate=2.0)


def test_arrays_are_read_only():
    g = random_genome(3)
    with pytest.raises(ValueError):
        g.inhibition_matrix[0, 0] = 1.0


# -- variation operators ---------------------------------------------------------------
def test_crossover_takes_every_gene_from_a_parent():
    a, b = random_genome(1), random_genome(2)
    rng = np.random.default_rng(0)
    for _ in range(50):
        c = crossover(a, b, rng)
        for name in ("diffusion_rate", "max_axon_length", "size_x"):
            assert getattr(c, name) in (getattr(a, name), getattr(b, name))
        for i in range(3):
            assert c.progenitor_secretion_rates[i] in (
                a.progenitor_secretion_rates[i],
                b.progenitor_secretion_rates[i],
            )
            row = c.inhibition_matrix[i]
            assert (row == a.inhibition_matrix[i]).all() or (row == b.inhibition_matrix[i]).all()
            k = c.diffusion_patterns[i]
            assert (k == a.diffusion_patterns[i]).all() or (k == b.diffusion_patterns[i]).all()


def test_crossover_of_different_morphogen_counts_takes_arrays_from_one_parent():
    a, b = random_genome(1), random_genome(2, num_morphogens=5)
    rng = np.random.default_rng(1)
    counts = set()
    for _ in range(30):
        c = crossover(a, b, rng)
        donor = a if c.num_morphogens == 3 else b
        counts.add(c.num_morphogens)
        assert (c.inhibition_matrix == donor.inhibition_matrix).all()
        assert (c.neuron_secretion_rates == donor.neuron_secretion_rates).all()
    assert counts == {3, 5}


def test_mutation_changes_one_kind_and_stays_valid():
    g = random_genome(5)
    rng = np.random.default_rng(5)
    changed = 0
    morphogen_counts = set()
    for _ in range(300):
        m = mutate(g, rng)  # Genome() validates every child
        changed += m != g
        morphogen_counts.add(m.num_morphogens)
        assert m.max_growth_steps >= 10 and m.size_x >= 1 and m.size_y >= 1
    assert changed > 250
    assert morphogen_counts == {3, 4}


def test_mutation_is_reproducible_from_the_generator():
    g = random_genome(9)
    a = [mutate(g, np.random.default_rng(11)) for _ in range(3)]
    b = [mutate(g, np.random.default_rng(11)) for _ in range(3)]
    assert a == b
