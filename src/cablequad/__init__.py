"""cablequad: a quadrotor UAV with a payload on a flexible cable (Goodarzi, Lee & Lee).

The public API is re-exported here; everything else lives in its own module.
"""

from importlib.metadata import PackageNotFoundError, version as _version

from .params import Params
from .state import State

try:
    __version__ = _version("cablequad")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+local"

__all__ = ["Params", "State", "__version__"]
