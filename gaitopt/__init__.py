"""gaitopt: simulate and optimise the gaits of CPG-driven swimming robots."""

__version__ = "0.1.0"
