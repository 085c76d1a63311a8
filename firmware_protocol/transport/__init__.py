"""Transports: move protocol messages over a CAN bus or serial ports, nothing more.

:class:`Transport` is the interface the link uses; :class:`CanTransport` wraps any python-can
bus, :class:`SerialTransport` any pyserial port or URL. Driver exceptions become
:class:`~firmware_protocol.errors.TransportError` here, once.
"""

from firmware_protocol.transport.base import Transport, TransportCounters
from firmware_protocol.transport.can_bus import CAN_ERR_BUSOFF, CanTransport
from firmware_protocol.transport.serial_port import SerialTransport

__all__ = ["Transport", "TransportCounters", "CanTransport", "SerialTransport", "CAN_ERR_BUSOFF"]
