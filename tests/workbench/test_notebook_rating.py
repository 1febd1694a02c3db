"""The rating notebook on a real Jupyter kernel: one item rated through the widget."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest

from hecg.research.rating.campaign import read_items
from hecg.research.rating.ratings_file import read_ratings
from tests.hecg.rating_helpers import EXAMPLE_CAMPAIGN

NOTEBOOK = Path(__file__).resolve().parents[2] / "notebooks" / "07_rating.ipynb"


@pytest.mark.slow
def test_the_notebook_rates_one_item_through_the_widget(tmp_path, monkeypatch):
    from nbclient import NotebookClient

    monkeypatch.setenv("HECG_NOTEBOOK_SESSIONS", str(tmp_path))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = NotebookClient(nb, kernel_name="python3", timeout=300, allow_errors=False,
                            resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    campaign = tmp_path / "05-campaign"
    ratings, problems = read_ratings(campaign / "ratings" / "notebook.jsonl")
    first = read_items(EXAMPLE_CAMPAIGN)[0].id
    assert problems == []
    assert [(r.item, r.verdict, r.rater, r.scripted) for r in ratings] == [
        (first, "sensible", "notebook", False)]
    assert ratings[0].comment.startswith("a transient fault")
    # the kernel displayed the widget (a widget view)
    views = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
             if "application/vnd.jupyter.widget-view+json" in o.get("data", {})]
    assert views
    printed = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                      for o in c.outputs if o.get("output_type") == "stream")
    assert "item 2 of 12, 1 rated" in printed
