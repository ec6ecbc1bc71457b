"""``simd_argsort`` gives the tie order of numpy's x86-simd-sort ``argsort``.

The published GA ranked with ``numpy.argsort`` on an x86-64 numpy that
dispatches to x86-simd-sort.  The golden vectors hold the orders of that
platform.  They must be reproduced everywhere, so a missing file fails.
The comparisons with this machine's ``numpy.argsort`` only make sense where
numpy itself reproduces the golden vectors (it has the dispatch).  Elsewhere
they are skipped, and the golden vectors alone are checked.
"""

import json
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from morphoplast.evo.simd_argsort import NETWORK_MAX, simd_argsort

ARGSORT_TIES = (
    Path(__file__).resolve().parents[1].parent
    / "shared"
    / "golden"
    / "ga_runs"
    / "argsort_ties.json"
)


@cache
def golden_cases() -> tuple[dict, ...]:
    if not ARGSORT_TIES.is_file():
        pytest.fail(
            f"golden data missing: {ARGSORT_TIES} (the tests need ../shared/golden beside the repo)"
        )
    cases = tuple(json.loads(ARGSORT_TIES.read_text())["cases"])
    assert cases, f"no cases in {ARGSORT_TIES}"
    return cases


@cache
def numpy_has_dispatch() -> bool:
    """Whether this machine's ``numpy.argsort`` gives the published orders."""
    return all(
        np.array_equal(np.argsort(np.asarray(c["fitness"], dtype=np.float64)), c["argsort"])
        for c in golden_cases()
    )


def require_dispatch() -> None:
    if not numpy_has_dispatch():
        pytest.skip("numpy here lacks the x86-simd-sort argsort dispatch: golden vectors only")


def test_golden_cases():
    for case in golden_cases():
        fitness = np.asarray(case["fitness"], dtype=np.float64)
        got = simd_argsort(fitness)
        assert got.dtype == np.int64
        assert got.tolist() == case["argsort"], case["name"]
        # The GA's ranking is the argsort reversed.
        assert got[::-1].tolist() == case["ranking"], case["name"]


def test_golden_cases_same_on_both_isas():
    # Up to 256 elements the AVX2 and AVX-512 networks are the same comparators.
    for case in golden_cases():
        fitness = np.asarray(case["fitness"], dtype=np.float64)
        assert simd_argsort(fitness, isa="avx2").tolist() == case["argsort"], case["name"]


def tie_heavy(rng: np.random.Generator, n: int, kind: int) -> np.ndarray:
    """float64 arrays with many ties, in several shapes."""
    if kind == 0:  # a few levels: integers 0..k-1, divided by 4
        return rng.integers(0, rng.integers(1, 6), n) / 4
    if kind == 1:  # signed zeros and infinities tie with their equals
        return rng.choice([-0.0, 0.0, 1.0, -1.5, np.inf, -np.inf], n)
    if kind == 2:  # half tied levels, half continuous
        levels = rng.integers(0, 3, n).astype(np.float64)
        return np.where(rng.random(n) < 0.5, levels, rng.normal(size=n))
    return rng.normal(size=n).round(1)  # continuous values rounded into ties


def test_matches_numpy_network_lengths():
    """Every length 1..256, many tie patterns, against this machine's numpy."""
    require_dispatch()
    rng = np.random.default_rng(20240611)
    compared = 0
    for n in range(1, NETWORK_MAX + 1):
        for kind in range(4):
            for _ in range(3):
                values = tie_heavy(rng, n, kind)
                assert np.array_equal(simd_argsort(values), np.argsort(values)), (n, kind)
                compared += 1
    assert compared == NETWORK_MAX * 12


def test_matches_numpy_with_nan():
    """Arrays with NaN go through libstdc++ std::sort, NaNs last."""
    require_dispatch()
    rng = np.random.default_rng(7)
    for t in range(300):
        n = int(rng.integers(1, 400))
        values = tie_heavy(rng, n, t % 4)
        values[rng.random(n) < rng.random() * 0.5] = np.nan
        values[rng.integers(n)] = np.nan  # at least one, or a long array takes the quicksort
        assert np.array_equal(simd_argsort(values), np.argsort(values)), (n, t)


def test_matches_numpy_quicksort_lengths():
    """Above 256 elements the order depends on the instruction set.

    Pick the one numpy uses here from a probe (the two differ on it), then
    hold it to many arrays.
    """
    require_dispatch()
    probe = np.random.default_rng(1).integers(0, 4, 1000).astype(np.float64)
    expected = np.argsort(probe)
    isas = [
        isa for isa in ("avx512", "avx2") if np.array_equal(simd_argsort(probe, isa=isa), expected)
    ]
    assert len(isas) == 1, f"numpy's quicksort order matches no single emulated ISA: {isas}"
    rng = np.random.default_rng(11)
    for t in range(60):
        n = int(rng.integers(NETWORK_MAX + 1, 3000))
        values = tie_heavy(rng, n, t % 4)
        assert np.array_equal(simd_argsort(values, isa=isas[0]), np.argsort(values)), (n, t)


def test_sorted_and_trivial_inputs():
    assert simd_argsort(np.array([])).tolist() == []
    assert simd_argsort(np.array([3.0])).tolist() == [0]
    ties = np.repeat([0.0, 1.0, 2.0], 200)  # sorted input returns the identity
    assert simd_argsort(ties).tolist() == list(range(600))


def test_rejects_bad_input():
    with pytest.raises(ValueError, match="1-D"):
        simd_argsort(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="isa"):
        simd_argsort(np.zeros(3), isa="neon")
