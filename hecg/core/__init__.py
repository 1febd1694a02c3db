"""The paper's core: the plan graph and how it is executed.

An action and what is observed of it (:mod:`~hecg.core.environment`), the plan graph of nodes
and typed edges (:mod:`~hecg.core.graph`, built by :mod:`~hecg.core.build`), the error matrix
that classifies a failure into a type, a source and a correction level
(:mod:`~hecg.core.emc`, the confidence its reports state calibrated by
:mod:`~hecg.core.calibration`), the softmax transition policy over the outgoing edges
(:mod:`~hecg.core.policy`, its parameters in :mod:`~hecg.core.params`), the executor that
walks the graph one step at a time (:mod:`~hecg.core.executor`, its state in
:mod:`~hecg.core.executor_state`, its events in :mod:`~hecg.core.events`), the measured error
of a step (:mod:`~hecg.core.measure`), local repair, replanning and the human at L4
(:mod:`~hecg.core.repair`, :mod:`~hecg.core.replanning`, :mod:`~hecg.core.human`,
:mod:`~hecg.core.operator`). Nothing here knows an environment, a model or a file format.
"""
