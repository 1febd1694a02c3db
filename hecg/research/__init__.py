"""The research tools: many episodes, and what is measured over them.

The batch benchmark and its sweeps (:mod:`~hecg.research.bench`, :mod:`~hecg.research.sweep`,
:mod:`~hecg.research.pool`), the paper's metrics and their statistics
(:mod:`~hecg.research.metrics`, :mod:`~hecg.research.stats`), tables, reports and plots
(:mod:`~hecg.research.bench_tables`, :mod:`~hecg.research.report`,
:mod:`~hecg.research.plots`), replay of a session (:mod:`~hecg.research.replay`), timelines,
diffs and drawings of graphs (:mod:`~hecg.research.timeline`, :mod:`~hecg.research.diff`,
:mod:`~hecg.research.graph_draw`, :mod:`~hecg.research.graph_figure`) and the experience
retrieval benchmark (:mod:`~hecg.research.ccgr_bench`).
"""
