"""``colony gap``: placeholder."""
