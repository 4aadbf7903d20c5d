"""The protocol's headers and payload layouts, as docs/protocol.md specifies them.

The headers are the Rust `#[repr(C)]` structs `schemas::wire::{Command, Reply}`, declared
here with ctypes under the iceoryx2 type names `cosim::Command` and `cosim::Reply`: a
service only opens when the name, size and alignment of its header agree on both sides.
"""

import ctypes

PROTOCOL_VERSION = 4
TEXT_CAPACITY = 256

# Command.kind
ADVANCE, FINISH, SAVE, LOAD = 1, 2, 3, 4
# Reply.kind
HELLO, STATE, BYE, ERROR, SAVED = 1, 2, 3, 4, 5
# Command.flags: append the particle snapshot to the fluid's State reply.
FLAG_SNAPSHOT = 1


class Command(ctypes.Structure):
    """Header of every orchestrator -> node message."""

    _fields_ = [
        ("kind", ctypes.c_uint32),
        ("iteration", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("step", ctypes.c_uint64),
        ("t", ctypes.c_double),
        ("dt", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        return "cosim::Command"


class Reply(ctypes.Structure):
    """Header of every node -> orchestrator message."""

    _fields_ = [
        ("kind", ctypes.c_uint32),
        ("value", ctypes.c_uint32),
        ("step", ctypes.c_uint64),
        ("t", ctypes.c_double),
        ("text_len", ctypes.c_uint32),
        ("text", ctypes.c_uint8 * TEXT_CAPACITY),
    ]

    @staticmethod
    def type_name() -> str:
        return "cosim::Reply"

    @classmethod
    def make(cls, kind: int, step: int = 0, t: float = 0.0, text: str = "", value: int = 0) -> "Reply":
        """A reply; `text` is cut to TEXT_CAPACITY bytes of UTF-8 at a character boundary."""
        data = text.encode()[:TEXT_CAPACITY].decode(errors="ignore").encode()
        reply = cls(kind=kind, value=value, step=step, t=t, text_len=len(data))
        ctypes.memmove(reply.text, data, len(data))
        return reply


# Scalars at the end of a membrane State payload, in this order.
MEMBRANE_SCALARS = ("volume", "lambda", "iterations", "residual", "energy", "solve_seconds", "work_external", "work_fluid")
# A fluid Hello payload.
FLUID_HELLO = ("particles", "fluid_particles", "spacing", "particle_mass")
# Scalars of a fluid State payload, after the loads, in this order.
FLUID_SCALARS = (
    "time", "substeps", "ppe_iterations", "ppe_max_iterations", "ppe_residual", "unknowns",
    "free_surface", "collisions", "min_distance", "max_speed", "courant",
    "seconds_neighbours", "seconds_explicit", "seconds_collision", "seconds_assemble",
    "seconds_solve", "seconds_correct", "seconds_step",
    "fluid_particles", "fluid_mass", "kinetic_energy", "fluid_area", "flux", "mean_vx", "potential_energy",
)
# Arrays of a fluid snapshot, K values each, in this order.
PARTICLE_FIELDS = ("x", "y", "vx", "vy", "p", "kind", "id")


def path_from_payload(payload) -> str:
    """The path a Save or Load command carries: one UTF-8 byte per value."""
    return bytes(int(v) for v in payload).decode()


def membrane_in_len(n: int) -> int:
    """Membrane Advance payload: [f_p (N), f_v (N)]."""
    return 2 * n


def membrane_out_len(n: int) -> int:
    """Membrane State payload: [eta (N), eta_t (N), MEMBRANE_SCALARS]."""
    return 2 * n + len(MEMBRANE_SCALARS)


def fluid_out_len(n: int, valves: int = 0, particles: int = 0) -> int:
    """Fluid State payload: [f_p (N), f_v (N), FLUID_SCALARS, valve angles (V), snapshot]."""
    return 2 * n + len(FLUID_SCALARS) + valves + particles * len(PARTICLE_FIELDS)
