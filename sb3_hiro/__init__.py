"""HIRO for Stable-Baselines3."""

from sb3_hiro.version import __version__

__all__ = ["__version__"]
