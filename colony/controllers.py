"""Every controller under one import: ``from colony.controllers import RuleController``.

The code lives in :mod:`colony.control`; this module is the documented place users import from.
"""

from colony.control.controllers import Centre, Controller, RandomController, RuleController, check_observations
from colony.control.mlp import MLPController

__all__ = ["Centre", "Controller", "MLPController", "RandomController", "RuleController", "check_observations"]
