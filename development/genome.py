"""The MorphoNAS genome: fields, validation, JSON, the flat [0, 1] vector and seeded sampling.

A genome is a plain record of numbers (spec section 1). Everything that reads one from
outside (JSON files, flat vectors, user dicts) goes through :func:`Genome.from_dict` or
:func:`decode`, which validate and fail with one :class:`GenomeError` naming the field.
"""

from __future__ import annotations

import hashlib
import json
import math
import random
import struct
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

SCALAR_FLOATS = (
    "diffusion_rate",
    "division_threshold",
    "cell_differentiation_threshold",
    "axon_growth_threshold",
    "axon_connect_threshold",
    "self_connect_isolated_neurons_fraction",
    "weight_adjustment_target",
    "weight_adjustment_rate",
)
"""The eight float genes, in the reference's sampling (and hashing) order."""

SCALAR_INTS = ("max_growth_steps", "size_x", "size_y", "num_morphogens", "max_axon_length")
ARRAYS = (
    "progenitor_secretion_rates",
    "neuron_secretion_rates",
    "inhibition_matrix",
    "diffusion_patterns",
)

# Random-sampling ranges of spec section 1 (numpy Generator.uniform(low, high)).
SAMPLING_RANGES = {
    "diffusion_rate": (0.05, 0.2),
    "division_threshold": (0.3, 0.7),
    "cell_differentiation_threshold": (0.3, 0.7),
    "axon_growth_threshold": (0.2, 0.5),
    "axon_connect_threshold": (0.4, 1.0),
    "self_connect_isolated_neurons_fraction": (0.0, 0.3),
    "weight_adjustment_target": (0.3, 0.7),
    "weight_adjustment_rate": (0.005, 0.02),
}
SECRETION_RANGE = (0.0, 0.5)
INHIBITION_RANGE = (0.0, 0.5)
KERNEL_RANGE = (0.0, 0.3)
AXON_LENGTH_RANGE = (2, 11)  # integers(2, 11): 2..10

# Flat-vector order of the 12 scalar genes (spec section 1), then the arrays.
FLAT_SCALARS = (
    "max_growth_steps",
    "size_x",
    "size_y",
    "diffusion_rate",
    "division_threshold",
    "cell_differentiation_threshold",
    "axon_growth_threshold",
    "max_axon_length",
    "axon_connect_threshold",
    "self_connect_isolated_neurons_fraction",
    "weight_adjustment_target",
    "weight_adjustment_rate",
)
# Integer genes map piecewise-linearly: [min, mid] -> [0, 0.9], [mid, max] -> [0.9, 1].
INT_GENE_SCALES = {
    "max_growth_steps": (0, 200, 500),
    "size_x": (10, 40, 200),
    "size_y": (10, 40, 200),
    "max_axon_length": (1, 3, 10),
}

# JSON key order of the published genome files.
JSON_ORDER = (
    "max_growth_steps",
    "size_x",
    "size_y",
    "diffusion_rate",
    "num_morphogens",
    "division_threshold",
    "cell_differentiation_threshold",
    "axon_growth_threshold",
    "max_axon_length",
    "axon_connect_threshold",
    "self_connect_isolated_neurons_fraction",
    "weight_adjustment_target",
    "weight_adjustment_rate",
    "progenitor_secretion_rates",
    "neuron_secretion_rates",
    "inhibition_matrix",
    "diffusion_patterns",
)


class GenomeError(ValueError):
    """A genome (or genome file) that breaks the rules of spec section 1."""


@dataclass(frozen=True, eq=False)
class Genome:
    """One MorphoNAS genome. Arrays are read-only float64; use :meth:`replace` to vary it."""

    max_growth_steps: int
    size_x: int
    size_y: int
    num_morphogens: int
    diffusion_rate: float
    division_threshold: float
    cell_differentiation_threshold: float
    axon_growth_threshold: float
    max_axon_length: int
    axon_connect_threshold: float
    self_connect_isolated_neurons_fraction: float
    weight_adjustment_target: float
    weight_adjustment_rate: float
    progenitor_secretion_rates: np.ndarray
    neuron_secretion_rates: np.ndarray
    inhibition_matrix: np.ndarray
    diffusion_patterns: np.ndarray

    def __post_init__(self) -> None:
        _validate(self)
        for name in ARRAYS:
            arr = np.array(getattr(self, name), dtype=np.float64)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    # -- conversions -------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Any) -> Genome:
        """Build from a MorphoNAS genome dict, or any dict carrying one under ``"genome"``."""
        if isinstance(data, dict) and "genome" in data and isinstance(data["genome"], dict):
            data = data["genome"]
        if not isinstance(data, dict):
            raise GenomeError(f"a genome must be a JSON object, got {type(data).__name__}")
        missing = [k for k in JSON_ORDER if k not in data]
        if missing:
            raise GenomeError(f"genome is missing field(s): {', '.join(missing)}")
        unknown = sorted(set(data) - set(JSON_ORDER))
        if unknown:
            raise GenomeError(f"genome has unknown field(s): {', '.join(unknown)}")
        values: dict[str, Any] = {}
        for name in SCALAR_INTS:
            values[name] = _as_int(name, data[name])
        for name in SCALAR_FLOATS:
            values[name] = _as_float(name, data[name])
        n = values["num_morphogens"]
        if n < 3:
            raise GenomeError(f"genome field 'num_morphogens': {n} must be >= 3")
        shapes = {
            "progenitor_secretion_rates": (n,),
            "neuron_secretion_rates": (n,),
            "inhibition_matrix": (n, n),
            "diffusion_patterns": (n, 3, 3),
        }
        for name, shape in shapes.items():
            values[name] = _as_array(name, data[name], shape)
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """The MorphoNAS JSON genome dict (plain Python numbers, published key order)."""
        out: dict[str, Any] = {}
        for name in JSON_ORDER:
            value = getattr(self, name)
            out[name] = value.tolist() if isinstance(value, np.ndarray) else value
        return out

    def to_json(self, **kwargs: Any) -> str:
        return json.dumps(self.to_dict(), **kwargs)

    def replace(self, **changes: Any) -> Genome:
        """A copy with some fields changed (validated like any new genome)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return Genome(**values)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Genome):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(self.to_json())

    # -- derived ------------------------------------------------------------------------
    def reference_bytes(self) -> bytes:
        """The byte string the reference hashes (spec section 1): a 48-byte header with the
        eight float genes as float32, then the float64 arrays, each kernel after its (3, 3)
        shape. It seeds development and keys the GA's fitness cache."""
        head = struct.pack(
            "iiiffffffffi",
            self.max_growth_steps,
            self.size_x,
            self.size_y,
            *(getattr(self, name) for name in SCALAR_FLOATS),
            self.max_axon_length,
        )
        parts = [
            head,
            self.progenitor_secretion_rates.astype("<f8").tobytes(),
            self.neuron_secretion_rates.astype("<f8").tobytes(),
            self.inhibition_matrix.astype("<f8").tobytes(),
        ]
        for kernel in self.diffusion_patterns:
            parts += [struct.pack("ii", 3, 3), kernel.astype("<f8").tobytes()]
        return b"".join(parts)

    def development_seed(self) -> int:
        """The integer that seeds the reference's ``random.Random`` (spec section 1)."""
        return int.from_bytes(hashlib.md5(self.reference_bytes()).digest(), "big")


# -- validation helpers -------------------------------------------------------------------
def _as_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise GenomeError(f"genome field {name!r}: {value!r} is not an integer")
    if isinstance(value, float | np.floating) and (not math.isfinite(value) or value != int(value)):
        raise GenomeError(f"genome field {name!r}: {value!r} is not an integer")
    return int(value)


def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise GenomeError(f"genome field {name!r}: {value!r} is not a number")
    return float(value)


def _as_array(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise GenomeError(f"genome field {name!r}: not an array of numbers: {value!r}") from None
    if arr.shape != shape:
        raise GenomeError(
            f"genome field {name!r}: shape {arr.shape} does not match num_morphogens "
            f"(expected {shape})"
        )
    return arr


def check_integer_gene(name: str, value: Any) -> int:
    """One integer gene (``max_growth_steps``, ``size_x``, ``size_y``, ``num_morphogens``,
    ``max_axon_length``) by the genome's rules, as an int; e.g. a campaign's initial grid."""
    value = _as_int(name, value)
    if value < 1:
        raise GenomeError(f"genome field {name!r}: {value} must be a positive integer")
    if name == "num_morphogens" and value < 3:
        raise GenomeError(f"genome field 'num_morphogens': {value} must be >= 3")
    return value


def _validate(g: Genome) -> None:
    for name in SCALAR_INTS:
        value = getattr(g, name)
        if not isinstance(value, int | np.integer) or isinstance(value, bool):
            raise GenomeError(f"genome field {name!r}: {value!r} is not an integer")
        check_integer_gene(name, value)
    for name in SCALAR_FLOATS:
        value = getattr(g, name)
        if not (0.0 <= value <= 1.0):  # also rejects NaN
            raise GenomeError(f"genome field {name!r}: {value!r} is outside [0, 1]")
    n = g.num_morphogens
    shapes = ((n,), (n,), (n, n), (n, 3, 3))
    arrays = [np.asarray(getattr(g, name), dtype=np.float64) for name in ARRAYS]
    if [arr.shape for arr in arrays] == list(shapes):  # one check of all the values
        every = np.concatenate([arr.ravel() for arr in arrays])
        if ((every >= 0.0) & (every <= 1.0)).all():
            return
    for name, arr, shape in zip(ARRAYS, arrays, shapes, strict=True):  # the first error
        if arr.shape != shape:
            raise GenomeError(
                f"genome field {name!r}: shape {arr.shape} does not match num_morphogens "
                f"(expected {shape})"
            )
        bad = ~((arr >= 0.0) & (arr <= 1.0))
        if bad.any():
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            raise GenomeError(
                f"genome field {name!r}: entry {index} = {float(arr[index])!r} is outside [0, 1]"
            )


# -- files -----------------------------------------------------------------------------
def loads(text: str) -> Genome:
    """Parse one genome from JSON text (a bare genome or an object with ``"genome"``)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise GenomeError(f"malformed JSON: {exc}") from None
    return Genome.from_dict(data)


def load(path: str | Path) -> Genome:
    """Read one genome JSON file."""
    return loads(Path(path).read_text())


def save(genome: Genome, path: str | Path, **extra: Any) -> None:
    """Write a genome JSON file; ``extra`` keys (e.g. eta, decay) go beside ``"genome"``."""
    record = {"genome": genome.to_dict(), **extra} if extra else genome.to_dict()
    Path(path).write_text(json.dumps(record, indent=2) + "\n")


# -- random genomes --------------------------------------------------------------------
def random_genome(
    seed: int | np.random.Generator,
    size_x: int = 10,
    size_y: int = 10,
    max_growth_steps: int = 200,
    num_morphogens: int = 3,
) -> Genome:
    """Sample a genome exactly as the reference does (draw order of spec section 1).

    With an int seed this is ``default_rng(seed)``; the published CartPole pool genome of
    network ``i`` is ``random_genome(3_000_000 + i)``.
    """
    rng = np.random.default_rng(seed) if not isinstance(seed, np.random.Generator) else seed
    # The reference draws default sizes and step count even when the caller fixes them.
    rng.integers(10, 30)
    rng.integers(10, 30)
    rng.integers(100, 700)
    scalars = {name: float(rng.uniform(*SAMPLING_RANGES[name])) for name in SCALAR_FLOATS}
    max_axon_length = int(rng.integers(*AXON_LENGTH_RANGE))
    arrays = random_morphogen_arrays(rng, num_morphogens)
    return Genome(
        max_growth_steps=max_growth_steps,
        size_x=size_x,
        size_y=size_y,
        num_morphogens=num_morphogens,
        max_axon_length=max_axon_length,
        **scalars,
        **arrays,
    )


def random_morphogen_arrays(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """The four morphogen arrays drawn in reference order (also used by mutation)."""
    progenitor = rng.uniform(*SECRETION_RANGE, size=n)
    neuron = rng.uniform(*SECRETION_RANGE, size=n)
    inhibition = rng.uniform(*INHIBITION_RANGE, size=(n, n))
    np.fill_diagonal(inhibition, 0.0)
    for i in range(n):
        k = rng.integers(1, n + 1)
        idx = rng.choice(n, size=k, replace=False)
        inhibition[i, idx] = 0.0
    kernels = np.empty((n, 3, 3))
    for k in range(n):
        kernel = rng.uniform(*KERNEL_RANGE, size=(3, 3))
        kernels[k] = kernel / kernel.sum()
    return {
        "progenitor_secretion_rates": progenitor,
        "neuron_secretion_rates": neuron,
        "inhibition_matrix": inhibition,
        "diffusion_patterns": kernels,
    }


# -- flat vector -----------------------------------------------------------------------
def vector_length(num_morphogens: int) -> int:
    """12 scalars + 2n secretion rates + n^2 inhibitions + 9n kernel entries (54 for n=3)."""
    n = num_morphogens
    return 12 + 2 * n + n * n + 9 * n


def morphogens_for_length(length: int) -> int:
    """Invert :func:`vector_length`; raises if no morphogen count gives ``length``."""
    n = 3
    while vector_length(n) < length:
        n += 1
    if vector_length(n) != length:
        raise GenomeError(
            f"a flat genome vector has 12 + 11n + n^2 genes (54, 72, 92, ...); got {length}"
        )
    return n


def _encode_int(value: int, lo: int, mid: int, hi: int) -> float:
    if value <= mid:
        u = (value - lo) / (mid - lo) * 0.9
    else:
        u = 0.9 + (value - mid) / (hi - mid) * 0.1
    return min(max(u, 0.0), 1.0)


def _decode_int(u: float, lo: int, mid: int, hi: int) -> int:
    u = min(max(u, 0.0), 1.0)
    if abs(u - 1.0) < 1e-5:
        return hi
    value = lo + u / 0.9 * (mid - lo) if u <= 0.9 else mid + (u - 0.9) / 0.1 * (hi - mid)
    return min(max(round(value), 1), hi)


def encode(genome: Genome) -> np.ndarray:
    """The flat [0, 1] gene vector (spec section 1).

    Integer genes outside their (min, max) scale clamp to it, so e.g. a 9-wide grid (which
    mutation can produce) encodes as 10: the vector is exact only within those ranges.
    """
    head = []
    for name in FLAT_SCALARS:
        value = getattr(genome, name)
        head.append(
            _encode_int(value, *INT_GENE_SCALES[name]) if name in INT_GENE_SCALES else value
        )
    return np.concatenate(
        [
            np.asarray(head, dtype=np.float64),
            genome.progenitor_secretion_rates,
            genome.neuron_secretion_rates,
            genome.inhibition_matrix.ravel(),
            genome.diffusion_patterns.ravel(),
        ]
    )


def decode(vector: Any) -> Genome:
    """Genome from a flat vector; the morphogen count follows from its length.

    Genes are clamped to [0, 1]; kernels that no longer sum to 1 are re-normalised.
    """
    v = np.asarray(vector, dtype=np.float64)
    if v.ndim != 1:
        raise GenomeError(f"a flat genome vector must be 1-D, got shape {v.shape}")
    if not np.isfinite(v).all():
        raise GenomeError("a flat genome vector must be finite")
    n = morphogens_for_length(v.size)
    v = np.clip(v, 0.0, 1.0)
    values: dict[str, Any] = {"num_morphogens": n}
    for i, name in enumerate(FLAT_SCALARS):
        scale = INT_GENE_SCALES.get(name)
        values[name] = _decode_int(float(v[i]), *scale) if scale else float(v[i])
    rest = v[12:]
    values["progenitor_secretion_rates"] = rest[:n]
    values["neuron_secretion_rates"] = rest[n : 2 * n]
    values["inhibition_matrix"] = rest[2 * n : 2 * n + n * n].reshape(n, n)
    values["diffusion_patterns"] = _normalised(rest[2 * n + n * n :].reshape(n, 3, 3))
    return Genome(**values)


def _normalised(kernels: np.ndarray) -> np.ndarray:
    out = kernels.copy()
    for k, kernel in enumerate(kernels):
        total = kernel.sum()
        if total <= 0.0:
            out[k] = 1.0 / 9.0
        elif abs(total - 1.0) > 1e-12:  # leave already-normalised kernels bit for bit alone
            out[k] = kernel / total
    return out


def shuffled(items: list[int], seed: int) -> list[int]:
    """``random.Random(seed).sample(items, len(items))``: the reference's one random draw."""
    return random.Random(seed).sample(items, len(items))
