"""Executes every python block of docs/conventions.md."""
import re

import pytest
from conftest import ROOT

BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "conventions.md").read_text(), re.S)


@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_conventions_block(i):
    exec(compile(BLOCKS[i], f"conventions.md block {i}", "exec"), {})


def test_there_are_blocks():
    assert len(BLOCKS) >= 4
