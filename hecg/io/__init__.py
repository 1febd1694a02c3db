"""Safe reading and writing: the lowest layer every other package stands on.

Bounded, atomic file access (:mod:`~hecg.io.safeio`), checks of JSON values and record kinds
(:mod:`~hecg.io.jsonvalues`, :mod:`~hecg.io.records`) and text made safe for a terminal
(:mod:`~hecg.io.termtext`). Nothing here knows the plan graph.
"""
