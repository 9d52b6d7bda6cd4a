"""safemotion: fast and biomechanically safe robot motion."""

__version__ = "0.1.0"
