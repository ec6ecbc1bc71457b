"""Figure 1 of the paper for any genome: the grid at chosen steps, then the final network."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .genome import Genome  # noqa: E402
from .grow import GridState, develop_snapshots, final_weights  # noqa: E402
from .network import Connections, Network, controller_network  # noqa: E402


def morphogen_rgb(state: GridState) -> np.ndarray:
    """Morphogens 0, 1, 2 as the R, G, B channels of an (Y, X, 3) image, each channel
    stretched to its own range on the grid so that gradients stay visible near saturation."""
    m = state.morphogens[:3]
    lo = m.min(axis=(1, 2), keepdims=True)
    span = m.max(axis=(1, 2), keepdims=True) - lo
    rgb = np.where(span > 0, (m - lo) / np.where(span > 0, span, 1.0), np.clip(m, 0.0, 1.0))
    return np.transpose(rgb, (2, 1, 0))


def draw_grid(ax, state: GridState, title: str) -> None:
    ax.imshow(morphogen_rgb(state), origin="lower", interpolation="nearest")
    ids = state.neuron_ids()
    pos = state.position
    for source, target in final_weights(state):
        (sx, sy), (tx, ty) = pos[source], pos[target]
        ax.plot([sx, tx], [sy, ty], color="white", lw=0.8, alpha=0.8)
    px, py = np.nonzero(state.progenitor)
    if px.size:  # progenitors: small grey squares, so early steps show the growing tissue
        ax.scatter(px, py, marker="s", s=12, c="grey", edgecolors="white", linewidths=0.3, zorder=3)
    if ids.size:
        ax.scatter(
            pos[ids, 0],
            pos[ids, 1],
            marker="s",
            s=30,
            c="white",
            edgecolors="black",
            linewidths=0.4,
            zorder=3,
        )
    ax.set_title(
        f"{title}\n{ids.size} neurons, {len(final_weights(state))} connections", fontsize=9
    )
    ax.set_xticks([])
    ax.set_yticks([])


def draw_network(ax, net: Network, genome: Genome) -> None:
    """The final controller on its grid positions; inputs and outputs marked."""
    pos = net.positions.astype(float)
    for pre, post in zip(net.pre, net.post, strict=True):
        if pre == post:
            ax.plot(*pos[pre], marker="o", ms=10, mfc="none", mec="grey", lw=0.5)
            continue
        ax.annotate(
            "",
            xy=pos[post],
            xytext=pos[pre],
            arrowprops={"arrowstyle": "->", "color": "grey", "lw": 0.6, "alpha": 0.7},
        )
    colours = np.full(net.n_neurons, "lightgrey", dtype=object)
    colours[net.inputs] = "tab:green"
    colours[net.outputs] = "tab:red"
    both = np.intersect1d(net.inputs, net.outputs)
    colours[both] = "tab:orange"
    if net.n_neurons:
        ax.scatter(pos[:, 0], pos[:, 1], c=list(colours), s=60, edgecolors="black", zorder=3)
    for label, colour in (("input", "tab:green"), ("output", "tab:red"), ("both", "tab:orange")):
        ax.scatter([], [], c=colour, s=40, edgecolors="black", label=label)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    ax.set_xlim(-0.5, genome.size_x - 0.5)
    ax.set_ylim(-0.5, genome.size_y - 0.5)
    ax.set_aspect("equal")
    ax.set_title(
        f"network: {net.n_neurons} neurons, {net.n_edges} edges,\n"
        f"diameter {net.diameter}, T = {net.thinking_steps}",
        fontsize=9,
    )
    ax.set_xticks([])
    ax.set_yticks([])


def development_figure(
    genome: Genome,
    input_dim: int,
    output_dim: int,
    path: str | Path,
    steps: tuple[int, ...] = (2, 10),
) -> Connections:
    """Write the PNG; returns the developed connections."""
    last = genome.max_growth_steps
    shown = sorted({s for s in steps if s < last} | {last})
    conn, snapshots = develop_snapshots(genome, shown)
    net = controller_network(conn, input_dim, output_dim)
    fig, axes = plt.subplots(1, len(shown) + 1, figsize=(3.2 * (len(shown) + 1), 3.9))
    for ax, step, state in zip(axes[:-1], shown, snapshots, strict=True):
        draw_grid(ax, state, f"Step {step}" + (" (final)" if step == last else ""))
    draw_network(axes[-1], net, genome)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return conn
