"""The one error type that reaches the user as a single line (exit code 2, no traceback), and warnings."""

import sys


class InputError(Exception):
    """Bad user input: a file that is missing, malformed or inconsistent.

    The message is one line and names the file (or id) and the problem; the CLI prints it and exits 2.
    """

    exit_code = 2


def warn(message: str) -> None:
    """Tell the user about something the run goes on despite: one line on stderr."""
    print(f"slameval: warning: {message}", file=sys.stderr)
