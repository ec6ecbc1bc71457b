"""``--full-golden``: also run the tests marked ``full_golden`` (every golden row, slow)."""


def pytest_addoption(parser):
    parser.addoption(
        "--full-golden",
        action="store_true",
        help="run the full-golden-set tests (every non-stationary row)",
    )


def pytest_configure(config):
    config.addinivalue_line("markers", "full_golden: runs only with --full-golden")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--full-golden"):
        return
    kept = [i for i in items if "full_golden" not in i.keywords]
    deselected = [i for i in items if "full_golden" in i.keywords]
    if deselected:
        config.hook.pytest_deselected(items=deselected)
        items[:] = kept
