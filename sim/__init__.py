"""The truck simulator (the plant): driver, EMS, components, faults, sensors, cycles.

Public API (others depend on these names)::

    simulate(cycle, faults=(), seed=0, noise=True, duration=None, params=None) -> DataFrame
    Fault(name, size, t0);  parse_fault(text) -> Fault;  load_cycle(spec) -> DataFrame

It imports nothing of the C core: it is the plant, not the ECU.
"""

from .cycle import load_cycle
from .faults import Fault, parse_fault
from .simulate import simulate

__all__ = ["simulate", "Fault", "parse_fault", "load_cycle"]
