"""Each neuron's dominant morphogen (EXTENSIONS.md E2, read by ``morphogen_signed``).

The dominant morphogen of a neuron is the argmax of the morphogen concentrations of its
grid cell at the end of development (ties -> lowest index). Development itself is not
changed: :func:`develop_with_dominant` grows the genome once (``grown_state`` and
``finish``, as ``develop``) and returns the controller network with its ``dominant``
field set (state order = ascending ids).
"""

from __future__ import annotations

import numpy as np

from .grow import DEFAULT_LIMITS, finish, grown_state
from .network import controller_network


def dominant_of_state(state, neuron_ids: np.ndarray) -> np.ndarray:
    """argmax over morphogens at each neuron's cell (first maximum on ties)."""
    pos = state.position[np.asarray(neuron_ids, dtype=np.int64)]
    if pos.size == 0:
        return np.zeros(0, dtype=np.int64)
    conc = state.morphogens[:, pos[:, 0], pos[:, 1]]  # (n_morphogens, n_neurons)
    return np.argmax(conc, axis=0).astype(np.int64)


def develop_with_dominant(genome, input_dim: int, output_dim: int, limits=DEFAULT_LIMITS):
    """The controller of ``genome`` (as ``develop`` + ``controller_network``) with each
    neuron's dominant morphogen attached."""
    state = grown_state(genome, limits)
    net = controller_network(finish(state, genome), input_dim, output_dim)
    return net.with_dominant(dominant_of_state(state, net.neuron_ids))
