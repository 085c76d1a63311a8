"""Wire protocol between the host and the robots of a colony: bytes and buses, no simulation."""
