"""Who annotations are by: a name given once, remembered for the next sessions.

``hecg-tui replay SESSION --author NAME`` (or :func:`remember_author`) stores the name in
``$HECG_CONFIG_DIR/author`` (default ``$XDG_CONFIG_HOME/hecg/author``, that is
``~/.config/hecg/author``), one line of text. An annotation made without an author is by the
remembered name, else by ``$USER``, else by ``anonymous``.

Examples
--------
>>> import os, tempfile
>>> os.environ["HECG_CONFIG_DIR"] = tempfile.mkdtemp()
>>> remembered_author() is None
True
>>> remember_author("  Ada Lovelace ").name
'author'
>>> remembered_author(), default_author()
('Ada Lovelace', 'Ada Lovelace')
>>> del os.environ["HECG_CONFIG_DIR"]
"""

from __future__ import annotations

import os
from pathlib import Path

from hecg.exceptions import ConfigError

#: the longest author name kept
MAX_AUTHOR = 64


def config_dir() -> Path:
    """``$HECG_CONFIG_DIR``, else ``$XDG_CONFIG_HOME/hecg``, else ``~/.config/hecg``."""
    if os.environ.get("HECG_CONFIG_DIR"):
        return Path(os.environ["HECG_CONFIG_DIR"])
    base = os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config"
    return Path(base) / "hecg"


def author_file() -> Path:
    """Where the remembered author is stored."""
    return config_dir() / "author"


def check_author(name: str) -> str:
    """``name`` stripped, once it is one printable line of 1 to :data:`MAX_AUTHOR` characters.

    >>> check_author(" ada ")
    'ada'
    >>> check_author("a\\nb")
    Traceback (most recent call last):
    ...
    hecg.exceptions.ConfigError: --author must be one line of printable text, 1 to 64 characters
    """
    name = name.strip()
    if not name or len(name) > MAX_AUTHOR or not name.isprintable():
        raise ConfigError(f"--author must be one line of printable text, 1 to {MAX_AUTHOR} "
                          "characters")
    return name


def remember_author(name: str) -> Path:
    """Store ``name`` (checked) as the author of the next annotations; return the file."""
    from hecg.io.safeio import atomic_write

    name = check_author(name)
    path = author_file()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot remember the author in {path}: {exc.strerror}") from None
    return atomic_write(path, name + "\n", error=ConfigError)


def remembered_author() -> str | None:
    """The remembered author, or ``None`` (no file, or one that does not hold a name)."""
    try:
        return check_author(author_file().read_text(encoding="utf-8")[: MAX_AUTHOR * 4])
    except (OSError, UnicodeDecodeError, ConfigError):
        return None


def default_author() -> str:
    """The author of an annotation made without one: remembered, ``$USER`` or anonymous."""
    return remembered_author() or os.environ.get("USER", "") or "anonymous"


__all__ = ["MAX_AUTHOR", "author_file", "check_author", "config_dir", "default_author",
           "remember_author", "remembered_author"]
