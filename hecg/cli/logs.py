"""Where log lines go in the command-line tools: hecg's own warnings to stderr as one
``hecg: warning: ...`` line each; the libraries' lines (llama.cpp's, routed through its log
callback by :mod:`hecg.llm.embedded`) only with ``--verbose``.

>>> import logging
>>> setup_logging(False)
>>> logging.getLogger("hecg.llm.llama_cpp").isEnabledFor(logging.WARNING)
False
>>> setup_logging(True)
>>> logging.getLogger("hecg.llm.llama_cpp").isEnabledFor(logging.INFO)
True
>>> setup_logging(False)
"""

from __future__ import annotations

import logging
import sys

LIBRARY_LOGGERS = ("hecg.llm.llama_cpp",)


class _Format(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        from hecg.io.termtext import visible

        if record.name in LIBRARY_LOGGERS:
            return f"{record.name.rsplit('.', 1)[-1]}: {visible(record.getMessage())}"
        return f"hecg: {record.levelname.lower()}: {visible(record.getMessage())}"


class _Stderr(logging.StreamHandler):
    """Writes to the ``sys.stderr`` of the moment (tests capture it)."""

    def __init__(self):
        super().__init__()

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


def setup_logging(verbose: bool = False) -> None:
    """hecg's warnings on stderr; with ``verbose`` its info lines and the libraries' too."""
    root = logging.getLogger("hecg")
    if not any(isinstance(h, _Stderr) for h in root.handlers):
        h = _Stderr()
        h.setFormatter(_Format())
        root.addHandler(h)
    root.setLevel(logging.DEBUG if verbose else logging.WARNING)
    for name in LIBRARY_LOGGERS:
        logging.getLogger(name).setLevel(logging.DEBUG if verbose else logging.CRITICAL + 1)


__all__ = ["setup_logging"]
