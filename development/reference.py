"""Plain Python/NumPy development (spec section 2), written to be read, not to be fast.

This is the oracle the compiled engine in :mod:`.grow` is tested against; both return the
same :class:`~.network.Connections` (every connection event's final weight per pair).
"""

from __future__ import annotations

import numpy as np

from .genome import Genome, shuffled
from .network import Connections

NEIGHBOURS = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))


def morphogen_roles(n: int) -> tuple[int, int, int, int, int]:
    """(division, differentiation, guidance, connect, weight) morphogen indices."""
    connect = 3 if n > 3 else 2
    weight = 4 if n > 4 else (3 if n == 4 else 2)
    return 0, 1, 2, connect, weight


def develop_reference(genome: Genome) -> Connections:
    from scipy.signal import convolve2d  # (0.8 s to import: only when used)

    g = genome
    X, Y, n = g.size_x, g.size_y, g.num_morphogens
    div, dif, guide, conn, wgt = morphogen_roles(n)
    M = np.zeros((n, X, Y))
    neuron = np.zeros((X, Y), dtype=np.int64)
    progenitor = np.zeros((X, Y), dtype=np.int64)
    position: dict[int, tuple[int, int]] = {}
    axons: dict[int, list[tuple[int, int]]] = {}
    weights: dict[tuple[int, int], float] = {}
    next_id = 1

    def wrap(x: int, y: int) -> tuple[int, int]:
        return x % X, y % Y

    start = (X // 2, Y // 2)
    progenitor[start] = next_id
    position[next_id] = start
    next_id += 1

    def connect(source: int, target: int) -> None:
        tx, ty = position[target]
        sx, sy = position[source]
        w = max(0.01, M[wgt, tx, ty] / (1.0 + np.sqrt((sx - tx) ** 2 + (sy - ty) ** 2)))
        s = 0.0
        for dx, dy in NEIGHBOURS:
            s += M[wgt][wrap(tx + dx, ty + dy)]
        if s > 0:
            w = max(0.01, M[wgt, tx, ty] / s)
        weights[(source, target)] = float(w)

    for _ in range(g.max_growth_steps):
        is_prog = (progenitor > 0).astype(np.float64)
        is_neuron = (neuron > 0).astype(np.float64)
        # 1. secrete
        if position:
            for k in range(n):
                a = is_prog * g.progenitor_secretion_rates[k]
                b = is_neuron * g.neuron_secretion_rates[k]
                M[k] = np.minimum(1.0, M[k] + (a + b))
        # 2. inhibit (sequential: later pairs see earlier updates)
        for i in range(n):
            for j in range(n):
                if i != j and g.inhibition_matrix[i, j] > 0:
                    M[i] = M[i] * (1.0 - g.inhibition_matrix[i, j] * M[j])
        # 3. diffuse
        r = g.diffusion_rate
        for k in range(n):
            D = convolve2d(M[k], g.diffusion_patterns[k], mode="same", boundary="wrap")
            M[k] = (1.0 - r) * M[k] + r * D
        # 4. divide
        occupied = (progenitor > 0) | (neuron > 0)
        chosen = []
        for x in range(X):
            for y in range(Y):
                if progenitor[x, y] and M[div, x, y] > g.division_threshold:
                    best, best_value = None, -np.inf
                    for dx, dy in NEIGHBOURS:
                        p = wrap(x + dx, y + dy)
                        if not occupied[p] and M[div][p] > best_value:
                            best, best_value = p, M[div][p]
                    if best is not None:
                        chosen.append(best)
        for p in chosen:
            if progenitor[p] == 0 and neuron[p] == 0:
                progenitor[p] = next_id
                position[next_id] = p
                next_id += 1
        # 5. differentiate
        for x in range(X):
            for y in range(Y):
                cell = progenitor[x, y]
                if cell and M[dif, x, y] > g.cell_differentiation_threshold:
                    progenitor[x, y] = 0
                    neuron[x, y] = cell
                    axons[cell] = [(x, y)]
        # 6. grow axons
        for cell in sorted(axons):
            axon = axons[cell]
            tip = axon[-1]
            if len(axon) > 1:
                target = neuron[tip]
                if target and M[conn][tip] >= g.axon_connect_threshold:
                    connect(cell, int(target))
                    axons[cell] = [position[cell]]
                    continue
            if len(axon) < g.max_axon_length:
                best, best_value = None, -np.inf
                for dx, dy in NEIGHBOURS:
                    p = wrap(tip[0] + dx, tip[1] + dy)
                    if p not in axon and M[guide][p] >= g.axon_growth_threshold:
                        if M[guide][p] > best_value:
                            best, best_value = p, M[guide][p]
                if best is not None:
                    axon.append(best)

    # final step: self-connect a fraction of the neurons with no input
    if g.self_connect_isolated_neurons_fraction > 0:
        has_input = {target for (_, target) in weights}
        isolated = [cell for cell in sorted(axons) if cell not in has_input]
        count = int(len(isolated) * g.self_connect_isolated_neurons_fraction)
        for cell in shuffled(isolated, g.development_seed())[:count]:
            p = position[cell]
            if M[conn][p] >= g.axon_connect_threshold:
                weights[(cell, cell)] = float(max(0.01, M[wgt][p]))

    neuron_ids = np.array(sorted(axons), dtype=np.int64)
    pairs = sorted(weights)
    return Connections(
        neuron_ids=neuron_ids,
        positions=np.array([position[c] for c in neuron_ids], dtype=np.int64).reshape(-1, 2),
        source=np.array([p[0] for p in pairs], dtype=np.int64),
        target=np.array([p[1] for p in pairs], dtype=np.int64),
        weight=np.array([weights[p] for p in pairs], dtype=np.float64),
    )
