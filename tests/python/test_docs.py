"""The ```python blocks of docs/python.md run as written (from the repository root), except
those whose first line says they are not run."""

from __future__ import annotations

import os
import re
from typing import List

import pytest

from conftest import ROOT


def blocks() -> List[str]:
    md = (ROOT / "docs" / "python.md").read_text()
    return [b for b in re.findall(r"```python\n(.*?)```", md, re.S) if "not run by" not in b.splitlines()[0]]


def test_there_are_examples() -> None:
    assert len(blocks()) >= 2


@pytest.mark.parametrize("code", blocks(), ids=lambda c: c.splitlines()[0][:40])
def test_doc_example_runs(code: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    exec(compile(code, "docs/python.md", "exec"), {"__name__": "docs_example"})
    assert os.getcwd() == str(ROOT)
