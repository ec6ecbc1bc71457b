"""Column layouts of the Parquet files the project writes (pools and sweeps).

A sweep is a directory of Parquet parts (``part-00000.parquet`` ...) plus a
``_manifest.json``; read it whole with ``pandas.read_parquet(directory)``. One row per
(network, switch step, grid point); per-episode values are lists over the sweep's seeds
(``manifest["seeds"]``, in order).
"""

from __future__ import annotations

import pyarrow as pa

_floats = pa.list_(pa.float64())
_ints = pa.list_(pa.int64())

POOL_SCHEMA = pa.schema([
    ("network_id", pa.int64()),  # seed - start_seed (the published ids), or control index
    ("seed", pa.int64()),  # genome sampling seed; control: the graph's sampling seed
    ("source", pa.string()),  # "morphonas" or "random" (the random-RNN control)
    ("source_network", pa.int64()),  # control: the network it is matched to; else = id
    ("genome", pa.string()),  # genome JSON (null for control graphs)
    ("edges", pa.string()),  # control graphs: JSON [[pre_id, post_id, weight], ...]
    ("n_neurons", pa.int64()),
    ("n_edges", pa.int64()),
    ("baseline_seeds", _ints),  # the reset seeds of the baseline episodes
    ("baseline_rewards", _floats),  # frozen network, one per episode
    ("baseline_mean", pa.float64()),
    ("stratum", pa.string()),  # spec section 5
])  # fmt: skip

SWEEP_SCHEMA = pa.schema([
    ("network_id", pa.int64()),
    ("source", pa.string()),
    ("stratum", pa.string()),  # the pool's stratum (baseline on the pool's own seeds)
    ("n_neurons", pa.int64()),
    ("n_edges", pa.int64()),
    ("variant", pa.string()),  # null: static
    ("switch_step", pa.int64()),  # null: static
    ("protocol", pa.string()),  # "always" | "off_on"
    ("eta", pa.float64()),
    ("decay", pa.float64()),
    ("rewards", _floats),  # plastic episodes
    ("phase1_rewards", _floats),
    ("phase2_rewards", _floats),
    ("lengths", _ints),
    ("mean_abs_dw", _floats),
    ("phase1_mean_abs_dw", _floats),
    ("phase2_mean_abs_dw", _floats),
    ("baseline_rewards", _floats),  # the frozen network on the same seeds and physics
    ("baseline_phase1_rewards", _floats),
    ("baseline_lengths", _ints),
])  # fmt: skip


def sweep_schema(param_names=()) -> pa.Schema:
    """``SWEEP_SCHEMA`` with one float64 column per named rule parameter of the grid (after
    ``decay``); with none it is ``SWEEP_SCHEMA`` itself."""
    if not param_names:
        return SWEEP_SCHEMA
    fields = list(SWEEP_SCHEMA)
    at = SWEEP_SCHEMA.get_field_index("decay") + 1
    extra = [pa.field(name, pa.float64()) for name in param_names]
    return pa.schema(fields[:at] + extra + fields[at:])
