"""Showing logged text in the workbench: as it is, never as markup, no control character.

Node ids, object names, notes, reasons and answers come from sessions, plan graphs and
models nobody vouches for. Every widget gets them as a :class:`rich.text.Text` built by
:func:`hecg.io.termtext.text` / :func:`hecg.io.termtext.line` (re-exported here), never inside a
markup string: Textual's widgets read strings as Textual markup, its tree labels as Rich
markup, and the two escape differently. Where Textual only takes a markup string (the
command palette), :func:`content_markup` escapes for Textual's own markup.

Examples
--------
>>> from textual.content import Content
>>> Content.from_markup(content_markup("\\\\[bold red]X [$accent]y")).plain
'\\\\[bold red]X [$accent]y'
>>> text("[/x]\\x1b]0;t\\x07").plain
'[/x]\\\\x1b]0;t\\\\x07'
"""

from __future__ import annotations

from hecg.io.termtext import line, text, visible, visible_text


def content_markup(value: object) -> str:
    """:func:`~hecg.io.termtext.visible` text as Textual content markup that shows it as it is.

    Textual reads ``[`` after a backslash as a plain ``[`` (and drops that backslash), so a
    backslash before every ``[`` is exact whatever precedes it; Textual's own ``escape``
    misses tags such as ``[$accent]``, ``[B]`` or ``[ bold]``.
    """
    return visible(value).replace("[", "\\[")


class PlainNotify:
    """Notifications show their message as it is (an error naming ``[GRAB] <cup> (3)``):
    never read as markup, every control character made visible."""

    def notify(self, message, *args, markup: bool = False, **kw):
        if kw.get("title"):
            kw["title"] = visible(kw["title"])
        return super().notify(visible(message, multiline=True), *args, markup=markup, **kw)


__all__ = ["content_markup", "line", "text", "visible", "visible_text", "PlainNotify"]
