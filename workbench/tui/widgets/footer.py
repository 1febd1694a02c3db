"""The step screens' footer: Textual's, recomposed only when the keys it shows change.

Textual's :class:`~textual.widgets.Footer` mounts all its keys again whenever the screen's
bindings change, and they change several times while a screen opens (mounted, its first
widget focused), each time to the same keys the footer already shows: a recompose of
every key (a style pass and a layout each) on the way to the first frame.
"""

from __future__ import annotations

from textual.screen import Screen
from textual.widgets import Footer

from workbench.tui.widgets.panel import KeptLines


class StepFooter(KeptLines, Footer):
    """A :class:`~textual.widgets.Footer` that recomposes once for bindings changed
    several times between two refreshes, and not at all when the keys it shows are those
    it shows already."""

    _recompose_pending = False
    _composed: tuple | None = None

    def shown_keys(self) -> tuple | None:
        """What :meth:`compose` makes keys of: the screen's shown bindings with whether
        each is enabled and its tooltip (``None`` before the bindings are known)."""
        if not getattr(self, "_bindings_ready", True) or not self.is_attached:
            return None
        palette = self.app.COMMAND_PALETTE_BINDING if self.show_command_palette else None
        return tuple((key, b.key, b.action, b.description, b.group, b.tooltip, enabled, tip)
                     for key, (_, b, enabled, tip) in self.screen.active_bindings.items()
                     if b.show or key == palette) + (self.compact, palette)

    def compose(self):
        self._composed = self.shown_keys()
        yield from super().compose()

    def bindings_changed(self, screen: Screen) -> None:
        if not self._recompose_pending:
            super().bindings_changed(screen)

    def call_after_refresh(self, callback, *args, **kwargs) -> bool:
        if callback == self.recompose:
            self._recompose_pending = True
        return super().call_after_refresh(callback, *args, **kwargs)

    async def recompose(self) -> None:
        self._recompose_pending = False
        if self._composed is not None and self.shown_keys() == self._composed:
            return
        await super().recompose()
