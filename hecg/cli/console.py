"""The consoles the ``hecg`` command prints through.

On a terminal a line is as wide as the terminal (tables fit it). Anywhere else (a file, a
pipe into ``grep``) nothing is wrapped: one printed line is one line of output, however
long, so that no field is cut in two (``-> \\nL1 wait_retry``).

Examples
--------
>>> import io
>>> buf = io.StringIO()
>>> c = console(file=buf)
>>> c.print("x " * 100)
>>> buf.getvalue().count("\\n")
1
"""

from __future__ import annotations

import sys
from typing import IO

from rich.console import Console

#: the width tables are laid out in when the output is not a terminal
PIPE_WIDTH = 160


def console(stderr: bool = False, file: IO[str] | None = None) -> Console:
    """A console for standard output (or ``stderr``, or ``file``): no markup highlighting,
    no emoji codes (``:thumbs_up:`` in a name is shown as it is); wrapped at the terminal's
    width on a terminal, never wrapped elsewhere."""
    stream = file if file is not None else (sys.stderr if stderr else sys.stdout)
    tty = bool(getattr(stream, "isatty", lambda: False)())
    return Console(file=file, stderr=stderr, highlight=False, emoji=False,
                   width=None if tty else PIPE_WIDTH, soft_wrap=not tty)


__all__ = ["PIPE_WIDTH", "console"]
