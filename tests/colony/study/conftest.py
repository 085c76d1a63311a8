"""The tiny study settings (tests/colony/study/tiny_study.py) as a fixture."""

import pytest

from colony.study.config import StudyConfig

from tiny_study import TINY


@pytest.fixture
def tiny():
    """A StudyConfig that runs a task in well under a second."""
    return StudyConfig(seeds=(0, 1), **TINY)
