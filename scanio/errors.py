"""The one error type for bad input that reaches the user as a single line (exit code 2, no traceback), and
how its messages count things."""


class InputError(Exception):
    """Bad user input: a file that is missing, malformed or inconsistent, or an option that does not fit.

    The message is one line and names the file (or id, or option) and the problem; the command lines of
    slameval and dslr print it and exit 2.
    """

    exit_code = 2


def counted(n: int, noun: str) -> str:
    """`n` of `noun` for a message: '0 scans', '1 scan', '3 scans' (plural: noun + 's')."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"
