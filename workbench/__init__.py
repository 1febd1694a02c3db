"""The people's side: the Textual app, notebook widgets, replay and annotation."""
