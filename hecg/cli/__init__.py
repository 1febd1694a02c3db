"""The ``hecg`` command line: the parser (:mod:`~hecg.cli.main`), the commands that run
episodes and benchmarks (:mod:`~hecg.cli.commands`), those that read sessions and results
(:mod:`~hecg.cli.research_commands`), and how steps are printed
(:mod:`~hecg.cli.formatting`).
"""
