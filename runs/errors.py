"""The one error type the command line reports without a traceback."""


class UsageError(Exception):
    """Bad command line, configuration or input; one line on stderr, exit status 2."""
