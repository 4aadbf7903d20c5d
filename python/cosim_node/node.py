"""The node side of the protocol: what every cosim node does, so that a solver only solves."""

import argparse
import math
import signal
import copy
import sys
import time
import traceback

import numpy as np

from .link import Link, PeerGone, Timeout
from .wire import (
    ADVANCE, BYE, ERROR, FINISH, FLUID_SCALARS, HELLO, LOAD, PROTOCOL_VERSION, SAVE, SAVED, STATE, Reply,
    fluid_out_len, path_from_payload,
    membrane_out_len,
)

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib


class Solver:
    """What a solver gives the node. Subclass it and override `hello`, `initial_state` and
    `advance`; `save` and `restore` default to a deep copy of the instance's attributes.

    Payloads are sequences of floats laid out as docs/protocol.md says for the role. The
    node writes the wall time of `advance` into the State: the membrane's `solve_seconds`,
    the fluid's `seconds_step`."""

    #: The solver's name, sent with Hello (the orchestrator shows it).
    name = "python"
    #: The header of the command being answered (its `flags`, `iteration`), set by the node.
    command = None

    def hello(self):
        """The Hello payload (membrane: the node positions x)."""
        raise NotImplementedError

    def initial_state(self):
        """The State payload of step 0."""
        raise NotImplementedError

    def advance(self, step, t, dt, inputs):
        """Take the step from `t` to `t + dt` that ends at step index `step`, with the
        Advance payload `inputs` (a numpy array); return the State payload after it."""
        raise NotImplementedError

    def save(self):
        """What `restore` needs to repeat a step from the state before it."""
        return copy.deepcopy(vars(self))

    def restore(self, saved):
        vars(self).update(copy.deepcopy(saved))

    def save_checkpoint(self, path):
        """Write the solver's whole state to the file `path`, in a format of its own, for a
        checkpoint of the run (`output.checkpoint_every`); `load_checkpoint` reads it back."""
        raise ProtocolError(
            f"the solver `{self.name}` cannot save checkpoints: it does not implement save_checkpoint(path)"
        )

    def load_checkpoint(self, path):
        """Carry on from the state `save_checkpoint` wrote to `path` (`cosim resume`);
        return the State payload of that state."""
        raise ProtocolError(
            f"the solver `{self.name}` cannot load checkpoints: it does not implement load_checkpoint(path)"
        )


class ProtocolError(Exception):
    """A command this node cannot answer (out of order, unknown)."""


def parse_args(argv=None):
    """`--run ID --role ROLE --scene FILE`, which cosim appends to the node's command; any
    other argument is left for the solver (`args.rest`)."""
    parser = argparse.ArgumentParser(description="a cosim node")
    parser.add_argument("--run", required=True)
    parser.add_argument("--role", default="membrane")
    parser.add_argument("--scene", required=True)
    args, rest = parser.parse_known_args(argv)
    args.rest = rest
    return args


def load_scene(path):
    """The resolved scene the node was given, every key spelled out, as a dict."""
    with open(path, "rb") as f:
        return tomllib.load(f)


def membrane_nodes(scene) -> int:
    """N, the membrane's node count: M + 1 with fixed ends, M with periodic ones."""
    m = scene["membrane"]
    return m["elements"] + (m["boundary"] == "fixed")


def run(make_solver, argv=None):
    """Run a node: `make_solver(scene)` builds the solver (a `Solver`) from the scene dict.
    Exits 0 after Finish; on an exception sends an Error reply with its text and exits 1;
    exits 1 when the orchestrator is gone."""
    sys.exit(_serve(make_solver, parse_args(argv)))


def _checkpoint(link, solver, cmd, inputs, step) -> int:
    """Answer Save (Saved) or Load (the loaded State); the step the node is then at."""
    path = path_from_payload(inputs)
    if cmd.kind == SAVE:
        solver.save_checkpoint(path)
        link.send(Reply.make(SAVED, step, cmd.t))
        return step
    out = np.array(solver.load_checkpoint(path), dtype=np.float64)
    link.send(Reply.make(STATE, cmd.step, cmd.t), out)
    return cmd.step


def _serve(make_solver, args) -> int:
    # A terminal's Ctrl-C (SIGINT) and hang-up (SIGHUP) reach the whole process group: cosim
    # gets them too and tells this node to finish, which it must live to hear.
    for sig in (signal.SIGINT, signal.SIGHUP):
        signal.signal(sig, lambda *_: None)
    scene = load_scene(args.scene)
    timeout, spin = scene["run"]["timeout"], scene["run"]["spin_us"] * 1e-6
    n = membrane_nodes(scene) if scene.get("membrane", {}).get("solver", "none") != "none" else 0
    max_len = membrane_out_len(n) if args.role == "membrane" else fluid_out_len(n)
    link = Link(args.run, args.role, max_len, spin)
    where = (0, 0.0)
    try:
        link.wait_for_peer(timeout)
        solver = make_solver(scene)
        link.send(Reply.make(HELLO, text=solver.name, value=PROTOCOL_VERSION), solver.hello())
        link.send(Reply.make(STATE), solver.initial_state())
        step, saved = 0, None
        while True:
            # The orchestrator may be busy for long (the other node's step): wait as long as
            # it lives; it is the one that decides when a node is silent too long.
            cmd, inputs = link.receive(math.inf, "the next command")
            where = (cmd.step, cmd.t)
            if cmd.kind == FINISH:
                link.send(Reply.make(BYE, step, cmd.t))
                return 0
            if cmd.kind in (SAVE, LOAD):
                step, saved = _checkpoint(link, solver, cmd, inputs, step), None
                continue
            if cmd.kind != ADVANCE:
                raise ProtocolError(f"unknown command kind {cmd.kind}")
            # Iteration 0 starts a step from the current state and saves it; a later
            # iteration of the same step (implicit coupling) repeats it from that save.
            if cmd.iteration == 0:
                if cmd.step != step + 1:
                    raise ProtocolError(f"asked for step {cmd.step} but the next step is {step + 1}")
                saved = (step, solver.save())
            elif saved is not None and saved[0] + 1 == cmd.step:
                solver.restore(saved[1])
            else:
                raise ProtocolError(
                    f"asked to repeat step {cmd.step} (iteration {cmd.iteration}), which was not started"
                )
            solver.command = cmd
            start = time.perf_counter()
            out = np.array(solver.advance(cmd.step, cmd.t, cmd.dt, inputs), dtype=np.float64)
            if args.role == "membrane" and out.size:
                out[-1] = time.perf_counter() - start
            elif args.role == "fluid" and out.size >= 2 * n + len(FLUID_SCALARS):
                out[2 * n + FLUID_SCALARS.index("seconds_step")] = time.perf_counter() - start
            step = cmd.step
            link.send(Reply.make(STATE, step, step * cmd.dt), out)
    except (PeerGone, Timeout) as e:
        print(f"{args.role} node: {e}", file=sys.stderr)
        return 1
    except Exception as e:  # the solver's failure is the orchestrator's to report
        traceback.print_exc()
        text = str(e) if isinstance(e, ProtocolError) else f"{type(e).__name__}: {e}"
        try:
            link.send(Reply.make(ERROR, where[0], where[1], text))
        except Exception:
            pass  # the orchestrator may be gone
        return 1
    finally:
        link.close()
