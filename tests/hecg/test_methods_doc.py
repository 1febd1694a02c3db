"""The Python code of docs/methods.md runs as it is."""

from __future__ import annotations

import re
from pathlib import Path

from hecg.methods.registry import method_names, unregister

DOC = Path(__file__).resolve().parents[2] / "docs" / "methods.md"


def test_the_third_party_method_of_the_docs_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    assert blocks
    code = blocks[0]
    assert 20 <= len(code.splitlines()) <= 50      # about 40 lines
    try:
        exec(compile(code, str(DOC), "exec"), {"__name__": "docs_methods"})
        assert "retry_then_replan" in method_names()
    finally:
        unregister("retry_then_replan")
    out = capsys.readouterr().out
    assert out.startswith("retry_then_replan ")
