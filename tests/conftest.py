"""``--full-golden``: also run the tests marked ``full_golden`` (every golden row, slow).

And numba's start for the package before any test: tests compile their own kernels with
plain ``numba.njit`` around the package's, and such a kernel loaded from numba's cache
calls C functions the package binds only when numba is first needed through it
(``_jit.c_function``, e.g. glibc's tanh): loaded before that, the call would jump to an
unbound symbol (a segmentation fault, seen when a test file ran alone on a warm cache)."""

from morphoplast import _jit


def pytest_addoption(parser):
    parser.addoption(
        "--full-golden",
        action="store_true",
        help="run the full-golden-set tests (every non-stationary row)",
    )


def pytest_configure(config):
    _jit.numba()  # binds the package's C functions (see above)
    config.addinivalue_line("markers", "full_golden: runs only with --full-golden")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--full-golden"):
        return
    kept = [i for i in items if "full_golden" not in i.keywords]
    deselected = [i for i in items if "full_golden" in i.keywords]
    if deselected:
        config.hook.pytest_deselected(items=deselected)
        items[:] = kept
