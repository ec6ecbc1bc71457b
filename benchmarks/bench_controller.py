"""Time the compiled controller step against NumPy's ``np.tanh(W @ x)``.

    python benchmarks/bench_controller.py

For each (N, E), in the reference's order (C-ordered W: sgemv_t; N >= 256 with
E < 16 N: the sequential sum), timed inside njit loops as an evaluator calls
them: ns per ``matvec_tanh(plan, ...)`` call, per ``matvec_tanh_raw(code, work,
...)`` call, per ``matvec_f32_raw`` call (the product alone); then ns per NumPy
``np.tanh(W @ x)`` call with the reference's C-ordered W, the speedup of the raw
form and its edges/s.
Every iteration feeds its output back as the next state (x <- 0.9 tanh(W x)
+ 0.01, the same in both loops), so calls cannot overlap: this is latency,
as in the controller's chain of thinking steps.
"""

from __future__ import annotations

import time
from functools import partial

import numpy as np
from morphoplast.evaluation.controller import (
    REFERENCE_W_ORDER,
    dense_weights,
    matvec_f32_raw,
    matvec_tanh,
    matvec_tanh_raw,
    prepare_matvec,
)
from numba import njit

CASES = [(25, 48), (100, 400), (400, 1100), (175, 800)]
F32 = np.float32


# Not cache=True: numba's cache would not notice edits to morphoplast.evaluation.controller.
@njit
def _loop_plan(plan, w, x, out, reps):
    for _ in range(reps):
        matvec_tanh(plan, w, x, out)
        for i in range(x.shape[0]):
            x[i] = out[i] * F32(0.9) + F32(0.01)


@njit
def _loop_raw(code, work, w, x, out, reps):
    for _ in range(reps):
        matvec_tanh_raw(code, work, w, x, out)
        for i in range(x.shape[0]):
            x[i] = out[i] * F32(0.9) + F32(0.01)


@njit
def _loop_product(code, work, w, x, out, reps):
    for _ in range(reps):
        matvec_f32_raw(code, work, w, x, out)
        for i in range(x.shape[0]):  # keep the state bounded without tanh
            x[i] = F32(0.5) if out[i] > F32(0.0) else F32(-0.25)


def _numpy_loop(W, x, reps):
    for _ in range(reps):
        x = np.tanh(W @ x) * F32(0.9) + F32(0.01)


def _best_ns(run, reps, repeat):
    """Best of ``repeat`` timings of ``run(reps)``, in ns per repetition."""
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        run(reps)
        best = min(best, (time.perf_counter() - t) / reps)
    return best * 1e9


def _bench_one(plan, post, pre, w, x0, w_order) -> None:
    n, e = plan.n_neurons, plan.n_edges
    wp = w[plan.edge_order]
    args = (plan.code, plan.work, wp)
    out = np.empty(n, np.float32)
    _loop_plan(plan, wp, x0.copy(), out, 10)  # compile
    _loop_raw(*args, x0.copy(), out, 10)
    _loop_product(*args, x0.copy(), out, 10)
    ns_plan = _best_ns(partial(_loop_plan, plan, wp, x0.copy(), out), 200_000, 7)
    ns_raw = _best_ns(partial(_loop_raw, *args, x0.copy(), out), 200_000, 7)
    ns_prod = _best_ns(partial(_loop_product, *args, x0.copy(), out), 200_000, 7)
    W = dense_weights(n, post, pre, w, order=w_order)
    ns_np = _best_ns(partial(_numpy_loop, W, x0), 20_000, 3)
    print(
        f"{n:5d} {e:6d} {plan.order:>10} {ns_plan:8.0f} {ns_raw:8.0f} {ns_prod:8.0f} "
        f"{ns_np:9.0f} {ns_np / ns_raw:8.1f} {e / ns_raw * 1e9:9.3g}"
    )


def main() -> None:
    rng = np.random.default_rng(0)
    head = ("N", "E", "order", "plan ns", "raw ns", "Wx ns", "numpy ns", "speedup", "edges/s")
    print("{:>5} {:>6} {:>10} {:>8} {:>8} {:>8} {:>9} {:>8} {:>9}".format(*head))
    for n, e in CASES:
        keys = rng.choice(n * n, size=e, replace=False)
        post, pre = keys // n, keys % n
        w = rng.normal(0, 1, e).astype(np.float32)
        x0 = rng.uniform(-1, 1, n).astype(np.float32)
        plan = prepare_matvec(n, post, pre)  # the reference's rule: sgemv_t or sequential
        _bench_one(plan, post, pre, w, x0, REFERENCE_W_ORDER)


if __name__ == "__main__":
    main()
