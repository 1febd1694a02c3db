"""The retrieval panel: the top-k experience subgraphs, each expandable into nodes and edges.

Until the first retrieval the panel is one line (:class:`NoRetrievalPanel`); the tree takes
its place then (:meth:`workbench.tui.widgets.step_view.StepView.show`): a tree costs about a
fifth of the live screen's first frame, and no episode retrieves before its first failure.
"""

from __future__ import annotations

from rich.text import Text
from textual.widgets import Tree

from workbench.panels import RetrievalItem
from workbench.tui.text import line, text
from workbench.tui.widgets.panel import LinePanel

NOTHING = "nothing retrieved (no failure yet, or --retrieval none)"


class RetrievalPanel(Tree):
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
            self.root.add_leaf(NOTHING)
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


class NoRetrievalPanel(LinePanel):
    """The retrieval panel before anything was retrieved: the line the tree shows then."""

    BORDER_TITLE = RetrievalPanel.BORDER_TITLE

    def __init__(self, **kw):
        super().__init__(**kw)
        self.set_rows([Text(NOTHING)])

    def show(self, items: list[RetrievalItem]) -> None:
        """Nothing to show (the step view puts the tree in this panel's place for items)."""
        if items:
            raise ValueError("retrieved subgraphs are shown by a RetrievalPanel")
