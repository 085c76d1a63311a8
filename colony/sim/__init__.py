"""Simulation: grid worlds and their generators, the robot's geometry, the compiled kernels, the
batched core (:class:`~colony.sim.swarm.Swarm`), the per-step rewards (:mod:`colony.sim.rewards`), the
PettingZoo env and rendering.

Knows nothing of controllers or learning; everything public is re-exported by :mod:`colony`.
"""
