"""Control: the :class:`~colony.control.controllers.Controller` interface, the rule, random and MLP
controllers, and rollouts that drive the simulator with any of them.
"""
