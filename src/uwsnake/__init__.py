"""uwsnake: modelling, simulation, guidance and control of underwater snake robots."""
__version__ = "0.1.0"
