"""The wire format itself: the layout table, message types, payload codec, CAN and serial framing.

Pure functions of bytes and messages (sans-IO): nothing here opens a port or keeps time.
Everything public is re-exported by :mod:`firmware_protocol`.
"""
