"""Write a cosim node in Python: subclass `Solver`, hand it to `run`; the SDK speaks the
protocol of docs/protocol.md (services, handshake, steps, repeats, errors, liveness)."""

from .formula import Formula
from .link import Link
from .node import Solver, load_scene, membrane_nodes, parse_args, run
from .wire import FLUID_HELLO, FLUID_SCALARS, MEMBRANE_SCALARS, PROTOCOL_VERSION

__all__ = ["FLUID_HELLO", "FLUID_SCALARS", "Formula", "Link", "MEMBRANE_SCALARS", "PROTOCOL_VERSION", "Solver", "load_scene", "membrane_nodes", "parse_args", "run"]
