"""hecg: Hierarchical Error-Corrective Graph execution of LLM-generated plans."""

__version__ = "0.1.0"
