"""``python -m hecg.ccgr export STORE OUT.json | import IN.json STORE``: an experience store
written as a JSON experience file for sharing, or a JSON file's episodes added to a store
(see :mod:`hecg.ccgr.share`)."""

from hecg.ccgr.share import main

if __name__ == "__main__":
    raise SystemExit(main())
