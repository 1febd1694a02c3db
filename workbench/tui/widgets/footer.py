"""The step screens' footer: the screen's shown keys on one line, drawn by one widget.

Textual's :class:`~textual.widgets.Footer` is a container of one widget per key, each styled,
laid out and composited apart, and composed again whenever the screen's bindings change
(several times while a screen opens). This footer draws the same line (each key, then its
description; the command palette's key on the right) as one widget that repaints when the
keys it shows change; a click on a key presses it.
"""

from __future__ import annotations

from typing import NamedTuple

from rich.text import Text
from textual import events
from textual.screen import Screen
from textual.widget import Widget


class FooterKey(NamedTuple):
    """One key the footer shows."""

    key: str            #: the key pressed when it is clicked
    display: str        #: how the key is written
    description: str
    action: str
    enabled: bool


class StepFooter(Widget):
    """The screen's shown bindings (one per action, the first), then the command palette's
    key at the right end; :attr:`keys` lists them."""

    ALLOW_SELECT = False
    COMPONENT_CLASSES = {"step-footer--key", "step-footer--description", "step-footer--bar"}
    DEFAULT_CSS = """
    StepFooter {
        dock: bottom;
        height: 1;
        width: 1fr;
        color: $footer-foreground;
        background: $footer-background;
        & > .step-footer--key {
            color: $footer-key-foreground;
            background: $footer-key-background;
            text-style: bold;
        }
        & > .step-footer--description {
            color: $footer-description-foreground;
            background: $footer-description-background;
        }
        & > .step-footer--bar {
            color: $foreground 20%;
        }
    }
    """

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self.keys: list[FooterKey] = []
        self.palette: FooterKey | None = None
        self._spans: list[tuple[int, int, FooterKey]] = []

    def on_mount(self) -> None:
        self.screen.bindings_updated_signal.subscribe(self, self._bindings_changed)
        self._bindings_changed(self.screen)

    def on_unmount(self) -> None:
        self.screen.bindings_updated_signal.unsubscribe(self)

    def _bindings_changed(self, screen: Screen) -> None:
        keys, palette = self.shown_keys(screen)
        if (keys, palette) != (self.keys, self.palette):
            self.keys, self.palette = keys, palette
            self.refresh()

    def shown_keys(self, screen: Screen) -> tuple[list[FooterKey], FooterKey | None]:
        """What the footer shows of ``screen``'s bindings: its keys, and the palette's."""
        app = self.app
        bindings = screen.active_bindings
        keys, actions = [], set()
        for _, binding, enabled, _ in bindings.values():
            if binding.show and binding.action not in actions:
                actions.add(binding.action)
                keys.append(FooterKey(binding.key, app.get_key_display(binding),
                                      binding.description, binding.action, enabled))
        palette = None
        if app.ENABLE_COMMAND_PALETTE and app.COMMAND_PALETTE_BINDING in bindings:
            _, binding, enabled, _ = bindings[app.COMMAND_PALETTE_BINDING]
            palette = FooterKey(binding.key, app.get_key_display(binding),
                                binding.description, binding.action, enabled)
        return keys, palette

    def render(self) -> Text:
        key_style = self.get_component_rich_style("step-footer--key")
        desc_style = self.get_component_rich_style("step-footer--description")
        line, spans = Text(no_wrap=True, overflow="crop", end=""), []
        for k in self.keys:
            start = line.cell_len
            line.append(f" {k.display} ", key_style if k.enabled else key_style + "dim")
            if k.description:
                line.append(f"{k.description} ", desc_style if k.enabled else desc_style + "dim")
            spans.append((start, line.cell_len, k))
        p = self.palette
        if p is not None:
            bar = self.get_component_rich_style("step-footer--bar")
            right = Text.assemble(("▏", bar), (p.display, key_style),
                                  (f" {p.description} ", desc_style))
            width = self.size.width
            room = max(0, width - right.cell_len)
            line.truncate(room, overflow="crop", pad=True)
            spans = [s for s in spans if s[1] <= room]
            spans.append((room, width, p))
            line.append_text(right)
        self._spans = spans
        return line

    def key_at(self, x: int) -> FooterKey | None:
        """The key drawn at column ``x``, if any."""
        return next((k for start, end, k in self._spans if start <= x < end), None)

    def on_click(self, event: events.Click) -> None:
        key = self.key_at(event.x)
        if key is None:
            return
        event.stop()
        if key.enabled:
            self.app.simulate_key(key.key)
        else:
            self.app.bell()
