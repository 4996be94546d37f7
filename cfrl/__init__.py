"""cfrl: Crazyflie 2.x operations joining classical control and reinforcement learning."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("cfrl")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+src"

__all__ = ["__version__"]
