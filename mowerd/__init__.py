"""mowerd: the perception daemon of a robotic lawn mower."""

__version__ = "0.1.0"
