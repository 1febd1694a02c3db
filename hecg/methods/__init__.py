"""Recovery methods beside HECG's: the peers a researcher would use instead, and the
registry of every method by name (:mod:`hecg.methods.registry`).

Each peer lives in its own module and follows one published closed loop, on the same plan,
world, faults, replanner (L3) and human (L4) as HECG: :mod:`~hecg.methods.retry_replan`,
:mod:`~hecg.methods.replan_always`, :mod:`~hecg.methods.assert_recover`,
:mod:`~hecg.methods.reflect`.
"""
