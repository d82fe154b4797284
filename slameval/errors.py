"""Warnings: what the user is told about something a run goes on despite."""

import sys


def warn(message: str) -> None:
    """Tell the user about something the run goes on despite: one line on stderr."""
    print(f"slameval: warning: {message}", file=sys.stderr)
