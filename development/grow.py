"""Compiled development (spec section 2): the grid state as arrays, advanced by numba kernels.

:func:`develop` grows a genome into :class:`~.network.Connections`; :func:`develop_snapshots`
does the same while recording the state at chosen steps. Both run the same kernels
(:func:`advance`), checked against the plain version in :mod:`.reference`.

Float64 arithmetic follows the reference operation by operation (no fast-math, no FMA):
development is a long chain of threshold comparisons, so one ulp can grow another network.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._jit import njit
from .genome import Genome, GenomeError, shuffled
from .network import Connections
from .reference import NEIGHBOURS, morphogen_roles

_NEIGHBOURS = np.array(NEIGHBOURS, dtype=np.int64)


class DevelopmentLimitError(GenomeError):
    """A valid genome whose development is over a :class:`DevelopmentLimits` bound."""


@dataclass(frozen=True)
class DevelopmentLimits:
    """What one development may cost, so one genome cannot exhaust memory or stall a batch.

    Memory grows with the grid (``size_x * size_y`` cells), time with cells x steps. The
    published genomes are 10x10 / 20x20 with 200 steps; evolution moves a grid side by 1
    and the step count by up to 20 per mutation, so GA genomes stay far inside the defaults.
    """

    max_cells: int = 250_000  # e.g. a 500 x 500 grid
    max_growth_steps: int = 10_000

    def __post_init__(self) -> None:
        for name in ("max_cells", "max_growth_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"limits.{name} must be a positive integer, got {value!r}")

    def check_shape(self, size_x: int, size_y: int, max_growth_steps: int) -> None:
        """Raise :class:`DevelopmentLimitError` naming the field and the limit it breaks."""
        cells = size_x * size_y
        if cells > self.max_cells:
            raise DevelopmentLimitError(
                f"genome fields 'size_x' x 'size_y': a {size_x} x {size_y} grid has {cells} "
                f"cells, over the development limit limits.max_cells = {self.max_cells}"
            )
        if max_growth_steps > self.max_growth_steps:
            raise DevelopmentLimitError(
                f"genome field 'max_growth_steps': {max_growth_steps} is over the development "
                f"limit limits.max_growth_steps = {self.max_growth_steps}"
            )

    def check(self, genome: Genome) -> None:
        self.check_shape(genome.size_x, genome.size_y, genome.max_growth_steps)


DEFAULT_LIMITS = DevelopmentLimits()


@dataclass
class GridState:
    """Everything development carries from one step to the next. Cell ids index the arrays."""

    step: int
    morphogens: np.ndarray  # (n, X, Y) float64
    neuron: np.ndarray  # (X, Y) cell id of the neuron there, 0 = none
    progenitor: np.ndarray  # (X, Y) cell id of the progenitor there, 0 = none
    position: np.ndarray  # (X*Y + 1, 2) grid position of cell id
    axon: np.ndarray  # (X*Y + 1, L, 2) axon positions of neuron id, [0] = soma
    axon_len: np.ndarray  # (X*Y + 1,) axon length, 0 = not a neuron
    counters: np.ndarray  # [next cell id, number of connection events]
    event_source: np.ndarray  # connection events in order; a repeated pair overwrites
    event_target: np.ndarray
    event_weight: np.ndarray

    @classmethod
    def start(cls, genome: Genome) -> GridState:
        X, Y, n = genome.size_x, genome.size_y, genome.num_morphogens
        cells = X * Y + 1
        state = cls(
            step=0,
            morphogens=np.zeros((n, X, Y)),
            neuron=np.zeros((X, Y), dtype=np.int64),
            progenitor=np.zeros((X, Y), dtype=np.int64),
            position=np.zeros((cells, 2), dtype=np.int64),
            axon=np.zeros((cells, axon_capacity(genome), 2), dtype=np.int64),
            axon_len=np.zeros(cells, dtype=np.int64),
            counters=np.array([2, 0], dtype=np.int64),
            event_source=np.zeros(64, dtype=np.int64),
            event_target=np.zeros(64, dtype=np.int64),
            event_weight=np.zeros(64),
        )
        state.progenitor[X // 2, Y // 2] = 1
        state.position[1] = (X // 2, Y // 2)
        return state

    @property
    def n_events(self) -> int:
        return int(self.counters[1])

    def neuron_ids(self) -> np.ndarray:
        return np.flatnonzero(self.axon_len).astype(np.int64)

    def copy(self) -> GridState:
        return GridState(self.step, *(getattr(self, f).copy() for f in _ARRAY_FIELDS))


def axon_capacity(genome: Genome) -> int:
    """Positions an axon can ever hold: at most max_axon_length, but it never revisits a
    cell (<= size_x * size_y) and grows by one per step from its soma (<= steps + 1); so a
    huge max_axon_length costs no memory and grows the same network."""
    return min(genome.max_axon_length, genome.size_x * genome.size_y, genome.max_growth_steps + 1)


_ARRAY_FIELDS = (
    "morphogens",
    "neuron",
    "progenitor",
    "position",
    "axon",
    "axon_len",
    "counters",
    "event_source",
    "event_target",
    "event_weight",
)


# -- kernels ------------------------------------------------------------------------------
# The kernels that allocate nothing are compiled without the runtime's reference counting
# (``_nrt=False``): otherwise a compiled function increments and decrements, atomically,
# the count of every array it receives or slices, on every call. In the per-axon calls
# that was 70% of development's time.
@njit(inline="always", cache=True)
def wrap(i, n):
    """``i % n`` for -1 <= i <= n (a grid neighbour's index), without an integer division."""
    if i < 0:
        return i + n
    if i >= n:
        return i - n
    return i


@njit(cache=True, _nrt=False)
def secrete(M, progenitor, neuron, progenitor_rates, neuron_rates):
    n, X, Y = M.shape
    for k in range(n):
        for x in range(X):
            for y in range(Y):
                a = progenitor_rates[k] if progenitor[x, y] else 0.0
                b = neuron_rates[k] if neuron[x, y] else 0.0
                M[k, x, y] = min(1.0, M[k, x, y] + (a + b))


@njit(cache=True, _nrt=False)
def inhibit(M, inhibition):
    n, X, Y = M.shape
    for i in range(n):
        for j in range(n):
            c = inhibition[i, j]
            if i != j and c > 0.0:
                for x in range(X):
                    for y in range(Y):
                        M[i, x, y] = M[i, x, y] * (1.0 - c * M[j, x, y])


@njit(inline="always", cache=True)
def _stencil(k, f0, f1, f2, c0, y, c2):
    """One cell of ``convolve_wrap`` (k: the kernel's 9 values, row by row): the terms in
    scipy's order (kernel row outer, column inner), from 0.0 (a -0 sum is +0, as in scipy)."""
    s = 0.0
    s += k[0] * f0[c0]
    s += k[1] * f0[y]
    s += k[2] * f0[c2]
    s += k[3] * f1[c0]
    s += k[4] * f1[y]
    s += k[5] * f1[c2]
    s += k[6] * f2[c0]
    s += k[7] * f2[y]
    s += k[8] * f2[c2]
    return s


@njit(cache=True, _nrt=False)
def convolve_wrap(field, kernel, out):
    """``scipy.signal.convolve2d(field, kernel, mode="same", boundary="wrap")``, same sum order."""
    X, Y = field.shape
    k = (kernel[0, 0], kernel[0, 1], kernel[0, 2], kernel[1, 0], kernel[1, 1], kernel[1, 2],
         kernel[2, 0], kernel[2, 1], kernel[2, 2])  # fmt: skip
    for x in range(X):
        # rows (x + 1 - a) % X for a = 0, 1, 2; columns (y + 1 - b) % Y likewise
        f0, f1, f2, o = field[wrap(x + 1, X)], field[x], field[wrap(x - 1, X)], out[x]
        for y in range(1, Y - 1):  # the inner columns
            o[y] = _stencil(k, f0, f1, f2, y + 1, y, y - 1)
        o[0] = _stencil(k, f0, f1, f2, wrap(1, Y), 0, Y - 1)  # the wrapped columns
        if Y > 1:
            o[Y - 1] = _stencil(k, f0, f1, f2, 0, Y - 1, Y - 2)


@njit(cache=True, _nrt=False)
def diffuse(M, kernels, rate, scratch):
    n, X, Y = M.shape
    keep = 1.0 - rate
    for k in range(n):
        convolve_wrap(M[k], kernels[k], scratch)
        for x in range(X):  # M[k] = (1 - rate) * M[k] + rate * scratch, no temporaries
            for y in range(Y):
                M[k, x, y] = keep * M[k, x, y] + rate * scratch[x, y]


@njit(cache=True, _nrt=False)
def divide(division, threshold, progenitor, neuron, position, counters, chosen):
    """chosen: int64[X * Y, 2] scratch. The grid is read before any cell is placed (the
    first loop only chooses), so "occupied" is the state at the start of the step."""
    X, Y = division.shape
    n_chosen = 0
    for x in range(X):
        for y in range(Y):
            if progenitor[x, y] and division[x, y] > threshold:
                best_x = -1
                best_y = -1
                best_value = -np.inf
                for d in range(8):
                    px = wrap(x + _NEIGHBOURS[d, 0], X)
                    py = wrap(y + _NEIGHBOURS[d, 1], Y)
                    occupied = progenitor[px, py] > 0 or neuron[px, py] > 0
                    if not occupied and division[px, py] > best_value:
                        best_x, best_y, best_value = px, py, division[px, py]
                if best_x >= 0:
                    chosen[n_chosen, 0] = best_x
                    chosen[n_chosen, 1] = best_y
                    n_chosen += 1
    for c in range(n_chosen):
        px, py = chosen[c, 0], chosen[c, 1]
        if progenitor[px, py] == 0 and neuron[px, py] == 0:
            cell = counters[0]
            progenitor[px, py] = cell
            position[cell, 0] = px
            position[cell, 1] = py
            counters[0] = cell + 1


@njit(cache=True, _nrt=False)
def differentiate(differentiation, threshold, progenitor, neuron, axon, axon_len):
    X, Y = differentiation.shape
    for x in range(X):
        for y in range(Y):
            cell = progenitor[x, y]
            if cell and differentiation[x, y] > threshold:
                progenitor[x, y] = 0
                neuron[x, y] = cell
                axon[cell, 0, 0] = x
                axon[cell, 0, 1] = y
                axon_len[cell] = 1


@njit(inline="always", cache=True, _nrt=False)
def connection_weight(Mw, sx, sy, tx, ty):
    """max(0.01, Mw/(1+d)) for a source at (sx, sy) and a target at (tx, ty), replaced by
    max(0.01, Mw/S) when the target's neighbourhood sum S > 0."""
    X, Y = Mw.shape
    xm, xp, ym, yp = wrap(tx - 1, X), wrap(tx + 1, X), wrap(ty - 1, Y), wrap(ty + 1, Y)
    s = 0.0  # the 8 neighbours summed in NEIGHBOURS order
    s += Mw[xm, ty]
    s += Mw[xp, ty]
    s += Mw[tx, ym]
    s += Mw[tx, yp]
    s += Mw[xm, ym]
    s += Mw[xm, yp]
    s += Mw[xp, ym]
    s += Mw[xp, yp]
    if s > 0.0:  # (the usual case: the distance form is then not needed)
        return max(0.01, Mw[tx, ty] / s)
    dx = sx - tx
    dy = sy - ty
    return max(0.01, Mw[tx, ty] / (1.0 + np.sqrt(dx * dx + dy * dy)))


@njit(cache=True)
def with_event_room(events_src, events_tgt, events_w, used, room):
    """The event buffers, doubled until ``room`` more events fit after the ``used`` ones
    (grown here, once per step, so that ``grow_axons`` writes events without returning
    reallocated arrays, whose reference counting costs more than the step's arithmetic)."""
    size = events_src.size
    while size < used + room:
        size *= 2
    if size == events_src.size:
        return events_src, events_tgt, events_w
    src, tgt, w = np.zeros(size, np.int64), np.zeros(size, np.int64), np.zeros(size)
    src[:used] = events_src[:used]
    tgt[:used] = events_tgt[:used]
    w[:used] = events_w[:used]
    return src, tgt, w


@njit(inline="always", cache=True, _nrt=False)
def axon_step(
    cell,
    guidance,
    connect,
    growth_threshold,
    connect_threshold,
    neuron,
    axon,
    axon_len,
    on_axon_mark,
):
    """One growth step of ``cell``'s axon. Returns the target neuron's id when the axon
    connects (it is then reset to its soma), 0 when it grew, -1 when nothing changed.
    on_axon_mark: int64[X, Y] scratch, all < 0 before and after: the axon's cells are
    marked with the cell's id, so "is this neighbour on the axon?" is one lookup, not a
    scan of the axon per neighbour."""
    X, Y = guidance.shape
    length = axon_len[cell]
    tx, ty = axon[cell, length - 1, 0], axon[cell, length - 1, 1]
    if length > 1:
        target = neuron[tx, ty]
        if target and connect[tx, ty] >= connect_threshold:
            axon_len[cell] = 1
            return target
    if length == axon.shape[1]:
        return -1
    for i in range(length):
        on_axon_mark[axon[cell, i, 0], axon[cell, i, 1]] = cell
    best_x = -1
    best_y = -1
    best_value = -np.inf
    xs = (wrap(tx - 1, X), tx, wrap(tx + 1, X))  # (tx + dx) % X for dx = -1, 0, 1
    ys = (wrap(ty - 1, Y), ty, wrap(ty + 1, Y))
    for d in range(8):
        px = xs[_NEIGHBOURS[d, 0] + 1]
        py = ys[_NEIGHBOURS[d, 1] + 1]
        on_axon = on_axon_mark[px, py] == cell
        value = guidance[px, py]
        if not on_axon and value >= growth_threshold and value > best_value:
            best_x, best_y, best_value = px, py, value
    for i in range(length):  # unmark (a later cell may share these grid cells)
        on_axon_mark[axon[cell, i, 0], axon[cell, i, 1]] = -1
    if best_x < 0:
        return -1
    axon[cell, length, 0] = best_x
    axon[cell, length, 1] = best_y
    axon_len[cell] = length + 1
    return 0


@njit(inline="always", cache=True)
def write_event(k, cell, target, Mw, position, events_src, events_tgt, events_w):
    """Connection event ``k``: ``cell``'s axon reached neuron ``target``."""
    events_src[k] = cell
    events_tgt[k] = target
    events_w[k] = connection_weight(
        Mw, position[cell, 0], position[cell, 1], position[target, 0], position[target, 1]
    )


@njit(cache=True, _nrt=False)
def grow_axons(
    guidance,
    connect,
    Mw,
    growth_threshold,
    connect_threshold,
    neuron,
    position,
    axon,
    axon_len,
    counters,
    events_src,
    events_tgt,
    events_w,
    on_axon_mark,
):
    """One growth step of every axon, in cell order; a connection is appended to the event
    buffers (room for one per cell: ``with_event_room``)."""
    for cell in range(1, counters[0]):
        if axon_len[cell] == 0:
            continue
        target = axon_step(
            cell, guidance, connect, growth_threshold, connect_threshold, neuron, axon,
            axon_len, on_axon_mark
        )  # fmt: skip
        if target > 0:
            write_event(counters[1], cell, target, Mw, position, events_src, events_tgt, events_w)
            counters[1] += 1


@njit(cache=True, _nrt=False)
def _fixed_field_connections(
    cell,
    n_steps,
    guidance,
    connect,
    growth_threshold,
    connect_threshold,
    neuron,
    axon,
    axon_len,
    on_axon_mark,
    first_step,
    first_target,
    second_step,
    second_target,
    period,
    repeats,
):
    """``grow_axons_in_fixed_fields``' simulation of one axon (no allocation, so no
    reference counting of the arrays around each inlined ``axon_step``); returns its
    connection count."""
    t = 0
    while t < n_steps:
        t += 1
        target = axon_step(
            cell, guidance, connect, growth_threshold, connect_threshold, neuron, axon,
            axon_len, on_axon_mark
        )  # fmt: skip
        if target < 0:
            return 1 if first_step[cell] > 0 else 0
        if target == 0:
            continue
        if first_step[cell] == 0:
            first_step[cell], first_target[cell] = t, target
            continue
        second_step[cell], second_target[cell] = t, target
        period[cell] = t - first_step[cell]
        repeats[cell] = (n_steps - t) // period[cell]
        for _ in range((n_steps - t) % period[cell]):  # fewer steps than a period:
            axon_step(  # growth only, no connection
                cell, guidance, connect, growth_threshold, connect_threshold, neuron,
                axon, axon_len, on_axon_mark
            )  # fmt: skip
        return 2 + repeats[cell]
    return 1 if first_step[cell] > 0 else 0


@njit(cache=True)
def grow_axons_in_fixed_fields(
    n_steps,
    guidance,
    connect,
    Mw,
    growth_threshold,
    connect_threshold,
    neuron,
    position,
    axon,
    axon_len,
    counters,
    events_src,
    events_tgt,
    events_w,
    on_axon_mark,
):
    """``n_steps`` calls of ``grow_axons`` when the morphogens and cells no longer change:
    the same axons and the same events in the same order, without most of the steps.

    In fixed fields each axon follows its own map, so it is simulated alone until it
    stops changing (then it never changes again) or it has connected twice: from its
    first reset on it regrows the same path, so it connects again every P steps (P: the
    time between the two), to the same target with the same weight, and ends where
    ``(steps left) mod P`` more steps take it. The events are then written in the
    order the steps would append them: by step, and by cell within a step (a counting
    sort on the step, so the work is in proportion to the events, which the steps would
    write all the same).
    Returns the (maybe regrown) event buffers."""
    n_cells = counters[0]
    # per cell: step (1-based) and target of up to two simulated connections; after the
    # second, one every `period` steps to the second's target, `repeats` times
    first_step = np.zeros(n_cells, np.int64)
    first_target = np.zeros(n_cells, np.int64)
    second_step = np.zeros(n_cells, np.int64)
    second_target = np.zeros(n_cells, np.int64)
    period = np.ones(n_cells, np.int64)
    repeats = np.zeros(n_cells, np.int64)
    total = 0
    for cell in range(1, n_cells):
        if axon_len[cell] > 0:
            total += _fixed_field_connections(
                cell, n_steps, guidance, connect, growth_threshold, connect_threshold,
                neuron, axon, axon_len, on_axon_mark, first_step, first_target, second_step,
                second_target, period, repeats
            )  # fmt: skip
    # the events in the order the steps would append them: by step, and by cell within a
    # step. A counting sort on the step (the cells are visited in ascending order, and a
    # cell has one event per step at most); a series has one weight, the fields are fixed.
    slot = np.zeros(n_steps + 2, np.int64)  # becomes: where step t's next event goes
    for cell in range(1, n_cells):
        if first_step[cell] > 0:
            slot[first_step[cell] + 1] += 1
        for j in range(repeats[cell] + 1 if second_step[cell] > 0 else 0):
            slot[second_step[cell] + j * period[cell] + 1] += 1
    slot[0] = counters[1]
    for t in range(n_steps + 1):
        slot[t + 1] += slot[t]
    events_src, events_tgt, events_w = with_event_room(
        events_src, events_tgt, events_w, counters[1], total
    )
    for cell in range(1, n_cells):
        t = first_step[cell]
        if t > 0:
            write_event(slot[t], cell, first_target[cell], Mw, position, events_src,
                        events_tgt, events_w)  # fmt: skip
            slot[t] += 1
        t = second_step[cell]
        if t > 0:
            k = slot[t]
            write_event(k, cell, second_target[cell], Mw, position, events_src, events_tgt,
                        events_w)  # fmt: skip
            slot[t] += 1
            for j in range(1, repeats[cell] + 1):  # its repeats, with its weight
                m = slot[t + j * period[cell]]
                events_src[m], events_tgt[m], events_w[m] = cell, second_target[cell], events_w[k]
                slot[t + j * period[cell]] += 1
    counters[1] += total
    return events_src, events_tgt, events_w


@njit(cache=True, _nrt=False)
def same_bits(a, b):
    """Whether two C-contiguous arrays of one shape and 8-byte dtype hold the same bits."""
    x = a.reshape(-1).view(np.uint64)
    y = b.reshape(-1).view(np.uint64)
    for i in range(x.size):
        if x[i] != y[i]:
            return False
    return True


@njit(cache=True)
def advance(
    n_steps,
    M,
    neuron,
    progenitor,
    position,
    axon,
    axon_len,
    counters,
    events_src,
    events_tgt,
    events_w,
    progenitor_rates,
    neuron_rates,
    inhibition,
    kernels,
    diffusion_rate,
    division_threshold,
    differentiation_threshold,
    growth_threshold,
    connect_threshold,
    roles,
):
    """Run ``n_steps`` development steps in place; returns the (maybe regrown) event buffers.

    The morphogens and the cells evolve by themselves (axons change neither), and often
    come to a fixed point: a step that leaves M, the progenitors and the neurons bit for
    bit as they were (52 of 60 valid 10x10 pool genomes, at step 49 in the median of 200;
    13 of 30 20x20 ones). Every later step would leave them so too, so from then on only
    the axons grow, by periods (``grow_axons_in_fixed_fields``): the same final state.
    """
    div, dif, guide, conn, wgt = roles[0], roles[1], roles[2], roles[3], roles[4]
    scratch = np.empty(M.shape[1:])
    chosen = np.empty((M.shape[1] * M.shape[2], 2), dtype=np.int64)
    on_axon_mark = np.full(M.shape[1:], -1, dtype=np.int64)
    M_before = np.empty_like(M)
    progenitor_before = np.empty_like(progenitor)
    neuron_before = np.empty_like(neuron)
    for i in range(n_steps):
        M_before[:] = M
        progenitor_before[:] = progenitor
        neuron_before[:] = neuron
        secrete(M, progenitor, neuron, progenitor_rates, neuron_rates)
        inhibit(M, inhibition)
        diffuse(M, kernels, diffusion_rate, scratch)
        divide(M[div], division_threshold, progenitor, neuron, position, counters, chosen)
        differentiate(M[dif], differentiation_threshold, progenitor, neuron, axon, axon_len)
        if (
            same_bits(M, M_before)
            and same_bits(progenitor, progenitor_before)
            and same_bits(neuron, neuron_before)
        ):  # the fixed point: this step's axon step and all the later ones
            return grow_axons_in_fixed_fields(
                n_steps - i, M[guide], M[conn], M[wgt], growth_threshold, connect_threshold,
                neuron, position, axon, axon_len, counters, events_src, events_tgt, events_w,
                on_axon_mark
            )  # fmt: skip
        events_src, events_tgt, events_w = with_event_room(
            events_src, events_tgt, events_w, counters[1], counters[0]
        )
        grow_axons(
            M[guide],
            M[conn],
            M[wgt],
            growth_threshold,
            connect_threshold,
            neuron,
            position,
            axon,
            axon_len,
            counters,
            events_src,
            events_tgt,
            events_w,
            on_axon_mark,
        )
    return events_src, events_tgt, events_w


# -- drivers ------------------------------------------------------------------------------
def step(state: GridState, genome: Genome, n_steps: int = 1) -> GridState:
    """Advance ``state`` by ``n_steps`` growth steps (in place; also returned)."""
    n_steps = min(n_steps, genome.max_growth_steps - state.step)
    if n_steps <= 0:
        return state
    g = genome
    state.event_source, state.event_target, state.event_weight = advance(
        n_steps,
        state.morphogens,
        state.neuron,
        state.progenitor,
        state.position,
        state.axon,
        state.axon_len,
        state.counters,
        state.event_source,
        state.event_target,
        state.event_weight,
        g.progenitor_secretion_rates,
        g.neuron_secretion_rates,
        g.inhibition_matrix,
        g.diffusion_patterns,
        g.diffusion_rate,
        g.division_threshold,
        g.cell_differentiation_threshold,
        g.axon_growth_threshold,
        g.axon_connect_threshold,
        np.array(morphogen_roles(g.num_morphogens), dtype=np.int64),
    )
    state.step += n_steps
    return state


@njit(cache=True)
def last_event_of_each_pair(source, target, n_ids):
    """Indices of the last event of every (source, target) pair, pairs ascending (ids in
    [0, n_ids)). With few ids for the events (a pool genome: some 100 ids, 7,000 events)
    a table of every pair takes each one's latest event in one pass, then a scan lists
    them in pair order; otherwise two stable counting sorts (by target, then by source)
    keep each pair's events in time order, and the last of each run is kept. O(events +
    ids), any grid."""
    k = source.size
    if n_ids * n_ids <= 4 * k + 4096:
        latest = np.full(n_ids * n_ids, -1, dtype=np.int64)
        for i in range(k):
            latest[source[i] * n_ids + target[i]] = i
        last = np.empty(k, dtype=np.int64)
        m = 0
        for i in latest:
            if i >= 0:
                last[m] = i
                m += 1
        return last[:m]
    order = np.arange(k)
    for key in (target, source):
        start = np.zeros(n_ids + 1, dtype=np.int64)
        for i in range(k):
            start[key[i] + 1] += 1
        for v in range(n_ids):
            start[v + 1] += start[v]
        sorted_order = np.empty(k, dtype=np.int64)
        for i in order:
            sorted_order[start[key[i]]] = i
            start[key[i]] += 1
        order = sorted_order
    last = np.empty(k, dtype=np.int64)
    m = 0
    for j in range(k):
        i = order[j]
        if j + 1 == k or source[order[j + 1]] != source[i] or target[order[j + 1]] != target[i]:
            last[m] = i
            m += 1
    return last[:m]


def last_event_of_each_pair_numpy(source, target, n_ids):
    """``last_event_of_each_pair`` in NumPy: np.unique of the reversed pair keys."""
    key = np.asarray(source, np.int64) * n_ids + np.asarray(target, np.int64)
    _, last_from_end = np.unique(key[::-1], return_index=True)
    return key.size - 1 - last_from_end


@njit(cache=True)
def final_arrays(events_src, events_tgt, events_w, n_events, n_ids, axon_len):
    """(source, target, weight, neuron_ids, isolated) of a grown grid: every connected
    pair with its last weight (a repeated pair overwrites), sorted by (source, target);
    the neuron ids ascending; those of them that no connection reaches."""
    last = last_event_of_each_pair(events_src[:n_events], events_tgt[:n_events], n_ids)
    source, target, weight = events_src[last], events_tgt[last], events_w[last]
    neuron_ids = np.flatnonzero(axon_len).astype(np.int64)
    has_input = np.zeros(n_ids, dtype=np.bool_)
    has_input[target] = True
    isolated = neuron_ids[~has_input[neuron_ids]]
    return source, target, weight, neuron_ids, isolated


@njit(cache=True)
def with_self_loops(source, target, weight, cells, loop_weights, n_ids):
    """The connections with a new (cell, cell) pair of each of ``cells`` (none there yet),
    sorted by (source, target) again."""
    source = np.concatenate((source, cells))
    target = np.concatenate((target, cells))
    weight = np.concatenate((weight, loop_weights))
    order = np.argsort(source * n_ids + target)  # the pairs are distinct
    return source[order], target[order], weight[order]


def _final_arrays(state: GridState):
    return final_arrays(
        state.event_source, state.event_target, state.event_weight, state.n_events,
        int(state.counters[0]), state.axon_len
    )  # fmt: skip


def final_connections(state: GridState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(source, target, weight) of every connected pair, its last weight (a repeated pair
    overwrites), sorted by (source, target)."""
    return _final_arrays(state)[:3]


def final_weights(state: GridState) -> dict[tuple[int, int], float]:
    """``final_connections`` as {(source, target): weight}."""
    source, target, weight = final_connections(state)
    pairs = zip(source.tolist(), target.tolist(), strict=True)
    return dict(zip(pairs, weight.tolist(), strict=True))


def finish(state: GridState, genome: Genome) -> Connections:
    """The final self-connection step (spec section 2) and the network's arrays."""
    source, target, weight, neuron_ids, isolated = _final_arrays(state)
    fraction = genome.self_connect_isolated_neurons_fraction
    if fraction > 0:
        _, _, _, conn, wgt = morphogen_roles(genome.num_morphogens)
        count = int(isolated.size * fraction)
        cells, loop_weights = [], []
        for cell in shuffled(isolated.tolist(), genome.development_seed())[:count]:
            x, y = state.position[cell].tolist()
            if state.morphogens[conn, x, y] >= genome.axon_connect_threshold:
                cells.append(cell)
                loop_weights.append(max(0.01, float(state.morphogens[wgt, x, y])))
        if cells:
            source, target, weight = with_self_loops(
                source, target, weight, np.array(cells, dtype=np.int64),
                np.array(loop_weights), int(state.counters[0])
            )  # fmt: skip
    return Connections(
        neuron_ids=neuron_ids,
        positions=state.position[neuron_ids],
        source=source,
        target=target,
        weight=weight,
    )


def grown_state(genome: Genome, limits: DevelopmentLimits | None = DEFAULT_LIMITS) -> GridState:
    """The grid after all of ``genome``'s growth steps (before ``finish``); a genome over
    ``limits`` (None: no limits) raises :class:`DevelopmentLimitError` before any work."""
    if limits is not None:
        limits.check(genome)
    return step(GridState.start(genome), genome, genome.max_growth_steps)


def develop(genome: Genome, limits: DevelopmentLimits | None = DEFAULT_LIMITS) -> Connections:
    """Grow ``genome`` into its network (``finish`` of ``grown_state``)."""
    return finish(grown_state(genome, limits), genome)


def develop_snapshots(
    genome: Genome, steps: list[int], limits: DevelopmentLimits | None = DEFAULT_LIMITS
) -> tuple[Connections, list[GridState]]:
    """Grow ``genome``, keeping a copy of the grid after each of ``steps`` (1-based; the
    last step of development is ``genome.max_growth_steps``)."""
    if limits is not None:
        limits.check(genome)
    state = GridState.start(genome)
    snapshots = []
    for target in sorted(set(min(max(s, 0), genome.max_growth_steps) for s in steps)):
        step(state, genome, target - state.step)
        snapshots.append(state.copy())
    step(state, genome, genome.max_growth_steps - state.step)
    return finish(state, genome), snapshots
