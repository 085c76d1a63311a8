"""colony: grid-world robot colony simulation, controllers and learning."""

__version__ = "0.1.0"
