"""Write a cosim node in Python: subclass `Solver`, hand it to `run`; the SDK speaks the
protocol of docs/protocol.md (services, handshake, steps, repeats, errors, liveness)."""

from .formula import Formula
from .link import Link
from .node import Solver, load_scene, membrane_nodes, parse_args, run
from .wire import PROTOCOL_VERSION

__all__ = ["Formula", "Link", "PROTOCOL_VERSION", "Solver", "load_scene", "membrane_nodes", "parse_args", "run"]
