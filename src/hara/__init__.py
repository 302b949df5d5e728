"""hara: Human Activity Recognition and Anticipation from motion capture and eye gaze."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("hara")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
