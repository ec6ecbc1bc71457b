"""Ranking a population, with a choice of what happens to tied fitnesses.

CartPole fitness saturates at 1.0 with dozens of individuals tied, so the tie order picks
the elites and, in condition C, the reported best eta. Three orders:

* ``reference``: the published GA's, ``numpy.argsort(f)[::-1]`` on the float64 fitnesses
  (GA_EXACT.md section 6). On x86-64 numpy sorts float64 with Intel's x86-simd-sort,
  whose sorting network puts equal values in an order that is neither index order nor
  numpy's generic introsort; the published runs used that order. We use numpy's argsort
  only after checking it on the published tie cases (``argsort_ties.json``); where it
  fails them (another platform or numpy build), :func:`.simd_argsort.simd_argsort`, a
  pure emulation of the network, is used if it passes them, and otherwise ranking
  refuses: never a silently different order.
* ``stable``: best first, ties in population order (elites first, then children).
* ``random``: best first, ties in a random order drawn from a generator the caller seeds
  (the GA seeds it apart from the breeding draws), to test whether a finding depends on
  tie-breaking at all.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import numpy as np

from .simd_argsort import simd_argsort

TIES = ("reference", "stable", "random")
TIE_CASES = Path(__file__).with_name("argsort_ties.json")


class TieOrderUnavailable(RuntimeError):
    """This platform cannot give the published tie order."""


def _tie_cases() -> list[tuple[np.ndarray, np.ndarray]]:
    cases = json.loads(TIE_CASES.read_text())["cases"]
    return [(np.array(c["fitness"], dtype=np.float64), np.array(c["argsort"])) for c in cases]


def _reproduces_published_ties(argsort) -> bool:
    return all(np.array_equal(argsort(f), expected) for f, expected in _tie_cases())


ARGSORTS = (np.argsort, simd_argsort)
"""Tried in turn for ties=reference: numpy's own (fast, and the published code's call),
then the emulation of x86-simd-sort for platforms where numpy does not dispatch to it."""


@cache
def reference_argsort_function():
    """The first of :data:`ARGSORTS` that gives the published tie order on every published
    case; raises :class:`TieOrderUnavailable` if none does."""
    for argsort in ARGSORTS:
        if _reproduces_published_ties(argsort):
            return argsort
    raise TieOrderUnavailable(
        "ga.ties=reference needs the published tie order (numpy.argsort with x86-simd-sort, "
        f"GA_EXACT.md section 6), and neither numpy {np.__version__} here nor the emulation "
        f"gives it on the published cases ({TIE_CASES.name}); use ga.ties=stable or "
        "ga.ties=random, whose runs are valid but not the published ones"
    )


def rank(fitness, ties: str = "reference", rng: np.random.Generator | None = None) -> np.ndarray:
    """Indices of ``fitness`` best first, ties ordered as ``ties`` says."""
    f = np.asarray(fitness, dtype=np.float64)
    if ties == "reference":
        return reference_argsort_function()(f)[::-1]
    if ties == "stable":
        return np.argsort(-f, kind="stable")
    if ties == "random":
        if rng is None:
            raise ValueError("ties='random' needs a seeded generator")
        return np.lexsort((rng.random(f.size), -f))
    raise ValueError(f"unknown tie order {ties!r}; use one of {', '.join(TIES)}")
