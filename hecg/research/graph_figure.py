"""One plan-graph figure kept across the steps of an episode, for a widget's picture.

:func:`hecg.research.graph_draw.draw_graph` draws a whole figure (for ``hecg graph``); a notebook
widget showing the graph at every step keeps one :class:`GraphFigure` instead: the layout,
edges and node labels of a graph are drawn once and kept as pixels, a step only paints the
node boxes in their status colours and the edge taken (Agg canvas, no pyplot).
"""

from __future__ import annotations

from typing import Any

from hecg.io.termtext import visible
from hecg.research.graph_draw import (
    DPI,
    GraphDrawing,
    _check_fallbacks,
    _drawn_edges,
    _edge_artist,
    _frame,
    _legend,
    _new_figure,
    _node_artist,
)


class GraphFigure:
    """One plan-graph figure kept across the steps of an episode (a widget's picture).

    The layout, the edges and the node labels are drawn once per graph and kept as pixels;
    :meth:`png` of a drawing of the same graph only paints the node boxes in their status
    colours, the edge just taken, the title and the legend (of the statuses shown) over
    them, the labels laid on top (Agg canvas, no layout pass, no text drawn). A drawing of
    another graph (a replan spliced nodes in) is drawn anew.
    """

    def __init__(self, dpi: int = DPI, *, fallbacks: str = "plan"):
        _check_fallbacks(fallbacks)
        self.dpi, self.fallbacks = dpi, fallbacks
        self.ax = None
        self._key: tuple | None = None
        self._boxes: dict[str, Any] = {}

    @staticmethod
    def layout_key(drawing: GraphDrawing) -> tuple:
        """What the kept pixels depend on: everything but the statuses, the edge taken and
        the title's words."""
        return (bool(drawing.title),
                tuple((n.id, n.label, n.x, n.y, n.kind, n.origin, n.terminal)
                      for n in drawing.nodes),
                tuple((e.key, e.source, e.target, e.kind, e.colour, e.style, e.loop)
                      for e in drawing.edges))

    def _draw_layout(self, drawing: GraphDrawing) -> None:
        import numpy as np

        ax = self.ax = _new_figure(drawing, self.dpi, layout=None)
        fig, canvas = ax.figure, ax.figure.canvas
        w, h = fig.get_size_inches()     # fixed margins: no layout pass over the edges
        fig.subplots_adjust(left=0.1 / w, right=1 - 1.5 / w, bottom=0.1 / h,
                            top=1 - (0.4 if drawing.title else 0.1) / h)
        where = {n.id: (n.x, n.y) for n in drawing.nodes}
        for e in _drawn_edges(drawing, self.fallbacks, chosen=False):
            _edge_artist(ax, e, where, False)
        self._boxes = {n.id: _node_artist(ax, n) for n in drawing.nodes}
        labels = [_node_artist(ax, n, visible=False) for n in drawing.nodes]
        for t in labels:
            t.set_bbox(None)
        _frame(ax, drawing, ())
        ax.title.set_animated(True)
        ax.get_legend().set_animated(True)
        self._legend_statuses: set[str] | None = None
        renderer = canvas.get_renderer()
        for t in self._boxes.values():  # the boxes placed, then left out of the pixels
            t.update_bbox_position_size(renderer)
            t.set_visible(False)
        canvas.draw()
        self._background = canvas.copy_from_bbox(fig.bbox)
        renderer.clear()
        for t in labels:
            t.set_visible(True)
            t.draw(renderer)
            t.remove()
        text = np.asarray(renderer.buffer_rgba())
        self._mask = np.nonzero(text[..., 3])
        self._ink = text[self._mask][:, :3].astype(np.float32)
        self._alpha = text[self._mask][:, 3:].astype(np.float32) / 255.0

    def png(self, drawing: GraphDrawing) -> bytes:
        """``drawing`` as PNG bytes."""
        import numpy as np

        from hecg.research.timeline import array_png

        key = self.layout_key(drawing)
        if key != self._key:
            self._draw_layout(drawing)
            self._key = key
        ax = self.ax
        canvas = ax.figure.canvas
        renderer = canvas.get_renderer()
        used = {n.status for n in drawing.nodes}
        if used != self._legend_statuses:   # kept with the pixels until the statuses change
            canvas.restore_region(self._background)
            _legend(ax, drawing, used).set_animated(True)
            ax.get_legend().draw(renderer)
            self._legend_statuses = used
            self._with_legend = canvas.copy_from_bbox(ax.figure.bbox)
        canvas.restore_region(self._with_legend)
        where = {n.id: (n.x, n.y) for n in drawing.nodes}
        for e in _drawn_edges(drawing, self.fallbacks):
            if e.chosen:
                art = _edge_artist(ax, e, where, True)
                art.draw(renderer)
                art.remove()
        for n in drawing.nodes:
            box = self._boxes[n.id].get_bbox_patch()
            box.set_facecolor(n.colour)
            box.draw(renderer)
        if drawing.title:
            ax.title.set_text(visible(drawing.title))
            ax.title.draw(renderer)
        rgb = np.asarray(renderer.buffer_rgba())[..., :3].copy()
        under = rgb[self._mask].astype(np.float32)
        rgb[self._mask] = (under + (self._ink - under) * self._alpha + 0.5).astype(np.uint8)
        return array_png(rgb)


__all__ = ["GraphFigure"]
