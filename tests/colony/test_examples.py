"""The examples in colony's docstrings run: each is a doctest, checked here as Gymnasium checks its own."""

import doctest
import importlib
import pkgutil

import pytest

import colony

# Modules whose docstrings hold examples; every other module is checked to hold none that would not run.
EXAMPLES = ("colony.sim.env", "colony.rl.vector_env")


@pytest.mark.parametrize("name", EXAMPLES)
def test_the_docstring_examples_run_and_print_what_they_say(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False)
    assert result.attempted > 0, f"{name} has no doctest"
    assert result.failed == 0


def test_no_module_keeps_an_example_that_never_runs():
    quiet = []
    for info in pkgutil.walk_packages(colony.__path__, "colony."):
        if info.name.startswith("colony.hardware"):  # another team's; examples there are theirs to keep
            continue
        spec = importlib.util.find_spec(info.name)
        source = open(spec.origin, encoding="utf-8").read() if spec and spec.origin and spec.origin.endswith(".py") else ""
        if "Example::" in source:
            quiet.append(info.name)
    assert not quiet, f"literal-block examples nothing runs (write them as >>> doctests): {quiet}"
