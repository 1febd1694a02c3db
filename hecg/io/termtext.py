"""Text nobody trusts, shown on a terminal: controls made visible, Rich markup escaped.

Node ids, object names, session notes and the answers of language models come from files
that other people send. Printed as they are, an ``ESC ] 8`` sequence becomes a hyperlink,
``ESC ] 0`` retitles the window, a CSI (``0x9b``) moves the cursor, and ``[bold red]`` or a
stray ``[/x]`` is read as Rich markup (styled, or a MarkupError). Every place where such text
reaches a terminal goes through this module:

- :func:`visible`: every control character written as an escape (``\\x1b``, ``\\x9b``,
  ``\\u202e``), so the terminal receives none of them and the reader still sees they were
  there;
- :func:`text` and :func:`line`: a :class:`rich.text.Text` of :func:`visible` text, styled
  by the caller, never read as markup (``[bold red]kitchen[/]`` or ``[/x]`` are shown as
  those characters);
- :func:`visible_text`: the same for a :class:`~rich.text.Text` built elsewhere, its styles
  kept.

Text goes to a terminal as a :class:`~rich.text.Text`, never inside a markup string: Rich's
``escape`` cannot be exact for text that ends in a backslash (whether the backslash escapes
what follows depends on what follows), and Textual's markup is not Rich's.

Made visible: C0 controls (tab and carriage return included; a newline only where a block of
several lines is meant), DEL, C1 controls, lone surrogates (they cannot be written as UTF-8),
the bidirectional embedding, override and isolate marks, and the line and paragraph
separators.

Examples
--------
>>> visible("\\x1b]0;title\\x07kitchen")
'\\\\x1b]0;title\\\\x07kitchen'
>>> text("[/x]").plain
'[/x]'
>>> line(("#3", "bold"), " ", pad("[bold red]X", 12), "|").plain
'#3 [bold red]X |'
"""

from __future__ import annotations

import re

from rich.text import Text

_UNSAFE = ("\x00-\x09\x0b-\x1f\x7f-\x9f"     # C0 but the newline, DEL, C1
           "\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069"   # bidirectional marks
           "\u2028\u2029"                    # line and paragraph separators
           "\ud800-\udfff")                  # lone surrogates
#: one character a terminal must not receive, in a single line
UNSAFE = re.compile(f"[\n{_UNSAFE}]")
#: the same, a newline allowed (a block of several lines)
UNSAFE_BLOCK = re.compile(f"[{_UNSAFE}]")


_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _shown(m: re.Match) -> str:
    ch = m.group()
    c = ord(ch)
    return _NAMED.get(ch) or (f"\\x{c:02x}" if c < 0x100 else f"\\u{c:04x}")


def visible(value: object, multiline: bool = False) -> str:
    """``value`` as a string with every control character written as an escape.

    Parameters
    ----------
    value : the text (anything else is shown as ``str(value)``).
    multiline : keep newlines (a block of several lines); otherwise they are escaped too,
        so the result is one line.

    Returns
    -------
    str
        The text, unchanged where it holds no control character.

    Examples
    --------
    >>> visible("a\\x9b31mb\\nc")
    'a\\\\x9b31mb\\\\nc'
    >>> visible("a\\nb", multiline=True)
    'a\\nb'
    >>> visible(3)
    '3'
    """
    s = value if isinstance(value, str) else str(value)
    return (UNSAFE_BLOCK if multiline else UNSAFE).sub(_shown, s)


def pad(value: object, width: int) -> str:
    """:func:`visible` text padded with spaces to ``width`` characters (a column).

    >>> pad("\\x07", 6), pad("n1", 4)
    ('\\\\x07  ', 'n1  ')
    """
    return visible(value).ljust(width)


def text(value: object, style: str = "", multiline: bool = False) -> Text:
    """A :class:`rich.text.Text` of :func:`visible` text, in ``style`` (never read as markup).

    Examples
    --------
    >>> t = text("[bold red]X", "dim")
    >>> t.plain, str(t.style), t.spans
    ('[bold red]X', 'dim', [])
    """
    return Text(visible(value, multiline), style=style)


def line(*parts: object) -> Text:
    """One line of :func:`visible` text from ``parts``: each a value, or ``(value, style)``.

    Examples
    --------
    >>> t = line("e=", ("[red]1.0\\x1b[0m", "red"))
    >>> t.plain, [(s.start, s.end, s.style) for s in t.spans]
    ('e=[red]1.0\\\\x1b[0m', [(2, 17, 'red')])
    """
    out = Text()
    for part in parts:
        if isinstance(part, Text):
            out.append_text(visible_text(part))
        elif isinstance(part, tuple):
            value, style = part
            out.append(visible(value), style=style or None)
        else:
            out.append(visible(part))
    return out


def visible_text(t: Text) -> Text:
    """``t`` with its control characters made visible, each span kept on its characters.

    Examples
    --------
    >>> t = Text.assemble(("a\\x1bb", "bold"), " c")
    >>> v = visible_text(t)
    >>> v.plain, [(s.start, s.end, str(s.style)) for s in v.spans]
    ('a\\\\x1bb c', [(0, 6, 'bold')])
    """
    if not UNSAFE.search(t.plain):
        return t
    cuts = sorted({p for s in t.spans for p in (s.start, s.end) if 0 < p < len(t.plain)})
    out = Text(style=t.style, justify=t.justify, overflow=t.overflow, no_wrap=t.no_wrap,
               end=t.end)
    for piece in t.divide(cuts):
        shown = Text(visible(piece.plain))
        for span in piece.spans:   # each covers the whole piece after the cuts
            if span.end > span.start:   # a span left empty (its characters dropped) styles none
                shown.stylize(span.style)
        out.append_text(shown)
    return out


__all__ = ["visible", "pad", "text", "line", "visible_text", "UNSAFE", "UNSAFE_BLOCK"]
