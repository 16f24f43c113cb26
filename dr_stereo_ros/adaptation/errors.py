"""The errors of ``dr-stereo-adapt`` and the exit code each one ends it with."""

from __future__ import annotations

import enum


class ExitCode(enum.IntEnum):
    """Exit codes of ``dr-stereo-adapt``."""

    WRITTEN = 0       #: the adapted checkpoint was written
    BAD_INPUT = 1     #: unusable input (empty bag, no stereo topics, mixed sizes, ...)
    USAGE = 2         #: bad command line (argparse's code)
    BUDGET = 3        #: the time/step budget cannot fit one step and the final check
    REFUSED = 4       #: the guard refused every adapted state: nothing written
    INTERRUPTED = 130  #: Ctrl-C (the best accepted state so far was written, or nothing)


class AdaptInputError(ValueError):
    """The adaptation input cannot be used; the message says which input and why."""
