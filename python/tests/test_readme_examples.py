"""The README's Python examples, taken from README.md itself so that they cannot drift."""

from __future__ import annotations

import re

import pytest

from conftest import ROOT

EXAMPLES = dict(
    re.findall(r"<!-- test: (\S+) -->\n```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
)


def test_the_readme_has_both_examples():
    assert set(EXAMPLES) == {"python-can", "numpy"}


@pytest.mark.parametrize("name", ["python-can", "numpy"])
def test_readme_example_runs(name, monkeypatch, capsys):
    code = EXAMPLES[name]
    assert len(code.strip().splitlines()) <= 10, "the README promises 10-line examples"
    monkeypatch.chdir(ROOT)
    exec(compile(code, f"README.md:{name}", "exec"), {"__name__": "__readme__"})
