"""The records on disk: what an episode leaves behind, and how it is read back.

A session log of one episode (:mod:`~hecg.records.session`) and its step records
(:mod:`~hecg.records.step_records`), annotations on them (:mod:`~hecg.records.annotations`),
the result row of an episode (:mod:`~hecg.records.episode_result`) and files of such rows
(:mod:`~hecg.records.results`), the index of a sessions folder
(:mod:`~hecg.records.sessions_index`) and exports to other formats
(:mod:`~hecg.records.export`).
"""
