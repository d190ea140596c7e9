"""hybridiag: vehicle-level diagnosis for parallel-hybrid trucks.

The diagnosis itself is C (``csrc/``, compiled into ``hybridiag._hdcore``); this
package drives it from a truck simulator (``hybridiag.sim``), a CAN bus
(``hybridiag.can``) or recorded logs (``hybridiag.replay``).
"""

from .errors import HybridiagError, InputError, ParameterError

__all__ = ["HybridiagError", "InputError", "ParameterError", "Diagnoser"]
__version__ = "0.1.0"


def __getattr__(name: str):
    # Lazy, so that `hybridiag sim` does not pay for loading the C extension.
    if name == "Diagnoser":
        from .runtime import Diagnoser

        return Diagnoser
    raise AttributeError(name)
