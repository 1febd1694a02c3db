"""The notebook's retrieval picture and HTML panels with hostile names (real matplotlib, Agg).

A recovery handler or node named with ``$`` signs (``$\\frac{$``) made matplotlib read the
labels as mathtext and raise while drawing; every label is now drawn as it is.
"""

from __future__ import annotations

import pytest

from hecg.core.events import StepEvent
from hecg.io.termtext import visible
from tests.hecg.hostile import HOSTILE, assert_no_control
from workbench.notebook import views
from workbench.notebook.retrieval_plot import retrieval_figure, retrieval_png

PNG = b"\x89PNG\r\n\x1a\n"
DOLLARS = "$\\frac{$"           # not valid mathtext: drawing it as math raises
RETRIEVED = [{"score": 0.7, "semantic": 0.4, "structural": 0.3, "reason": "pays $5 $^",
              "task": "$x$ " + HOSTILE[3],
              "recovery": {"kind": "corr", "handler": DOLLARS, "success_rate": 0.5, "n": 4},
              "nodes": [{"id": "ep0/a3", "type": "action", "name": "$WALK$"},
                        {"id": "ep0/r3", "type": "recovery", "kind": "corr",
                         "handler": DOLLARS},
                        {"id": "ep0/" + HOSTILE[4], "type": "outcome", "error": "$_$"}],
              "edges": [{"source": "ep0/a3", "target": "ep0/r3",
                         "type": "failure_leads_to_recovery"}]}]


def _texts(fig):
    for ax in fig.axes:
        yield ax.title
        yield from ax.texts


def test_retrieval_picture_draws_dollar_names_as_they_are():
    fig = retrieval_figure(RETRIEVED)
    drawn = [t for t in _texts(fig) if t.get_text()]
    assert all(t.get_parse_math() is False for t in drawn)
    shown = "\n".join(t.get_text() for t in drawn)
    assert f"corr/{DOLLARS} worked" in shown           # the title
    assert f"r3\ncorr {DOLLARS}" in shown              # the recovery node's label
    assert "a3\n$WALK$" in shown and visible(HOSTILE[4]) in shown
    assert_no_control(shown)
    png = retrieval_png(RETRIEVED)                      # draws: no mathtext error
    assert png[:8] == PNG


@pytest.mark.parametrize("handler", ["$", "$$", "$x^$", "\\$ $\\", DOLLARS + HOSTILE[2]])
def test_any_handler_name_draws(handler):
    item = dict(RETRIEVED[0], recovery={"kind": "corr", "handler": handler},
                nodes=[{"id": "r", "type": "recovery", "kind": "corr", "handler": handler}],
                edges=[])
    assert retrieval_png([item])[:8] == PNG


def test_notebook_panels_show_hostile_names_as_they_are():
    ev = StepEvent(0, "action", HOSTILE[2], f"[WALK] <{HOSTILE[1]}> (1)", e=1.0, eps=0.1,
                   eps_max=1.0, retrieved=RETRIEVED)
    html = "".join([views.step_html(ev), views.retrieval_html(ev), views.emc_html(ev),
                    views.title_html(HOSTILE[3])])
    assert_no_control(html)
    assert visible(HOSTILE[2]) in html and visible(HOSTILE[3]) in html
    assert "[WALK] &lt;[bold red]kitchen[/]&gt; (1)" in html
