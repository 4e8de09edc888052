"""docs/api.md is executable: its ```python blocks run in order, in one namespace, in a scratch directory."""

from __future__ import annotations

import os
import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_api_doc_blocks_run(tmp_path, capsys):
    blocks = python_blocks(DOC.read_text())
    assert len(blocks) >= 5
    ns: dict = {"__name__": "__api_doc__"}
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        for k, code in enumerate(blocks):
            exec(compile(code, f"{DOC.name}[block {k + 1}]", "exec"), ns)  # noqa: S102 - our own docs
    finally:
        os.chdir(cwd)
    out = capsys.readouterr().out
    assert "refused: ice.thickness" in out
    assert (tmp_path / "run-tiny" / "report" / "index.html").exists()
    assert (tmp_path / "cracks.png").exists() and (tmp_path / "half.h5").exists()
