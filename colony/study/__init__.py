"""The study: the paper's claims tested over independent replicates, under the paper's settings and variants.

Modules, in the order data flows: :mod:`~colony.study.config` (every setting, from TOML or
flags), :mod:`~colony.study.learners` (the learned controllers as a registry),
:mod:`~colony.study.replicate` (one seed of one variant), :mod:`~colony.study.runner` (tasks on
a local pool or Ray, resumable), :mod:`~colony.study.claims` and :mod:`~colony.study.stats`
(what the paper claims and how strongly it holds), :mod:`~colony.study.report`,
:mod:`~colony.study.comparison` and :mod:`~colony.study.figures` (the outputs).
"""
