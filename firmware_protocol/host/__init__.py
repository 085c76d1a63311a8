"""The host side of a colony link: session policy, sequence bookkeeping, robot state, counters, the link.

Transports (:mod:`firmware_protocol.transport`) only move frames; this layer alone owns
deadlines, the watchdog, retries and statistics. Everything public is re-exported by
:mod:`firmware_protocol`.
"""
