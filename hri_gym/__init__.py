"""hri-gym: human-aware collision avoidance for robot arms (environments register on import)."""

__version__ = "0.1.0"
