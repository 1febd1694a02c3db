"""The retrieval panel: the top-k experience subgraphs, each expandable into nodes and edges."""

from __future__ import annotations

from textual.widgets import Tree

from workbench.panels import RetrievalItem
from workbench.tui.text import line, text
from workbench.tui.widgets.panel import KeptLines


class RetrievalPanel(KeptLines, Tree):
    BORDER_TITLE = "retrieval (CCGR)"

    def __init__(self, **kw):
        super().__init__("retrieved subgraphs", **kw)
        # set before mounting, without the watcher: a tree's every change asks for a new
        # layout of the screen, and the first frame would wait for each of them
        self.set_reactive(Tree.show_root, False)
        self._shown: list[RetrievalItem] | None = None
        self._fill([])

    def show(self, items: list[RetrievalItem]) -> None:
        if items == self._shown:
            return
        self.clear()
        self._fill(items)

    def _fill(self, items: list[RetrievalItem]) -> None:
        self._shown = items
        if not items:
            self.root.add_leaf("nothing retrieved (no failure yet, or --retrieval none)")
            return
        for it in items:
            # every label a Text: a string would be read as Rich markup
            node = self.root.add(line(it.title, "  ", (it.task, "dim")), expand=False)
            node.add_leaf(line(f"reason: {it.reason}"))
            node.add_leaf(line(f"semantic {it.semantic}, structural {it.structural}"))
            ns = node.add(line(f"nodes ({len(it.nodes)})"))
            for n in it.nodes:
                ns.add_leaf(text(n))
            es = node.add(line(f"edges ({len(it.edges)})"))
            for e in it.edges:
                es.add_leaf(text(e))
