"""Other encodings of the same controller (EXTENSIONS.md E3): NEAT, HyperNEAT, direct.

Every encoding turns its genome into the project's :class:`~morphoplast.development.Network`
record (neurons, weighted directed edges, input and output neurons) and is scored by the
same evaluator, fitness and conditions A / B / C as MorphoNAS; only the genome differs.
"""

from __future__ import annotations

ENCODINGS = ("morphonas", "neat", "hyperneat", "direct")


def check_encoding(name: str) -> str:
    """``name`` if it is a known encoding, else a ValueError that lists the known ones."""
    if name not in ENCODINGS:
        raise ValueError(f"unknown encoding {name!r}; known encodings: {', '.join(ENCODINGS)}")
    return name
