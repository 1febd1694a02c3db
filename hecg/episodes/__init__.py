"""One episode, set up and run: a configuration, an environment, a plan, an executor.

:mod:`~hecg.episodes.episode` turns an :class:`~hecg.episodes.episode.EpisodeConfig` into a
result; :mod:`~hecg.episodes.registry` finds environment families by name (built in, or from
``hecg.envs`` entry points), :mod:`~hecg.episodes.virtualhome_family` is the built-in family,
and :mod:`~hecg.episodes.llm_setup` connects a language model to an episode's planner and
transition policy.
"""
