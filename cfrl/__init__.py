"""cfrl: Crazyflie 2.x operations joining classical control and reinforcement learning."""

from importlib.metadata import PackageNotFoundError, version

from cfrl.maths_pin import pin as _pin_maths

# before any cfrl module loads numpy or torch: they read their dispatch settings only then
_pin_maths()

try:
    __version__ = version("cfrl")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+src"

__all__ = ["__version__"]
