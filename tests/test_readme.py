"""The README's Python examples run as written, each on its own."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)

# Smaller than the README's so the suite stays quick; the code is otherwise as written.
SHRINK = {"max_cycles=1000": "max_cycles=25", "100_000": "500"}


def test_the_readme_has_its_examples():
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_each_example_runs_in_a_fresh_namespace(index):
    code = BLOCKS[index]
    for old, new in SHRINK.items():
        code = code.replace(old, new)
    namespace: dict = {"__name__": f"readme_block_{index}"}
    exec(compile(code, f"README.md block {index}", "exec"), namespace)
