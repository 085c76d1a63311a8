"""Every controller under one import: ``from colony.controllers import RuleController``.

The code lives in :mod:`colony.control`; this module is the documented place users import from.
"""

from colony.control.controllers import Centre, Controller, RandomController, RuleController, check_observations
from colony.control.mlp import MLPController
from colony.control.policy import PolicyController

__all__ = ["Centre", "Controller", "MLPController", "PolicyController", "RandomController", "RuleController", "check_observations"]
