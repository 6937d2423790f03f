"""The README's Python snippets run exactly as written, in order, in one namespace."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"

#: A fenced block opened by ```python at the start of a line, up to the closing fence.
_PYTHON_BLOCK = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def python_blocks(text: str) -> list[str]:
    """The code of every ```python block of a Markdown text, in order."""
    return _PYTHON_BLOCK.findall(text)


def test_block_extraction_finds_only_python_blocks():
    text = "```bash\nexit 1\n```\n\n```python\nx = 1\n```\ntext\n```python\ny = x\n```\n"
    assert python_blocks(text) == ["x = 1\n", "y = x\n"]


def test_readme_snippets_run_as_written(tmp_path, monkeypatch):
    blocks = python_blocks(README.read_text(encoding="utf-8"))
    assert len(blocks) >= 2, "README lost its Quick start or its estimation snippet"
    monkeypatch.chdir(tmp_path)  # chain.to_urdf("yaftian.urdf") writes here
    namespace: dict = {"__name__": "readme"}
    for i, code in enumerate(blocks):
        exec(compile(code, f"README.md python block {i + 1}", "exec"), namespace)
    assert (tmp_path / "yaftian.urdf").is_file()
    # What the snippets claim: the estimation snippet, fed from the Quick start's equilibrium
    # (0.1 N along x at the tip), finds that contact. 10 mN: the lateral error is about 1 mN
    # at these noise levels (README, benchmarks/observer.py), the axial part is a prior.
    estimate = namespace["estimate"]
    assert estimate.status == "ok", f"the README's estimate says {estimate.status}"
    (contact,) = estimate.contacts
    assert abs(contact.arc_length - 0.04) < 2e-3
    np.testing.assert_allclose(contact.force[:2], [0.1, 0.0], atol=1e-2)
