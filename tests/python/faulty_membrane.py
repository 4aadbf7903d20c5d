"""A membrane node built on the SDK that misbehaves as its first argument says, at step 2
(tests/outside_node_faults.rs):

    wrong-size    a State one value short
    wrong-step    the State of step 2 stamped as step 3
    no-hello      opens nothing, says nothing: sleeps
    raises        advance raises an exception
    hangs         advance sleeps for 60 s (a hung solver: no CPU time)
    busy          advance computes for 3 s (slow but alive)
    old-protocol  Hello with protocol version 2
    nan           a State whose eta_t is NaN at node 3

Otherwise the membrane stays still at eta = 1.
"""

import sys
import time

import numpy as np

from cosim_node import Link, Solver, membrane_nodes, run
from cosim_node.wire import HELLO, STATE

MODE = sys.argv[1]


class Still(Solver):
    name = f"faulty ({MODE})"

    def __init__(self, scene):
        self.n = membrane_nodes(scene)
        self.x = np.linspace(0.0, scene["membrane"]["length"], self.n)

    def hello(self):
        return self.x

    def initial_state(self):
        return np.concatenate([np.ones(self.n), np.zeros(self.n), [self.x[-1], 0, 0, 0, 0, 0, 0, 0]])

    def advance(self, step, t, dt, inputs):
        if step == 2 and MODE == "raises":
            raise RuntimeError("the membrane tore at x = 0.5")
        if step == 2 and MODE == "hangs":
            time.sleep(60)
        if step == 2 and MODE == "busy":
            until = time.monotonic() + 3.0
            while time.monotonic() < until:
                pass
        state = self.initial_state()
        if step == 2 and MODE == "nan":
            state[self.n + 3] = float("nan")
        return state[:-1] if step == 2 and MODE == "wrong-size" else state


def send(link, header, payload=()):
    """The SDK's send with the header faults."""
    if MODE == "wrong-step" and header.kind == STATE and header.step == 2:
        header.step = 3
    if MODE == "old-protocol" and header.kind == HELLO:
        header.value = 2
    honest_send(link, header, payload)


honest_send, Link.send = Link.send, send

if __name__ == "__main__":
    if MODE == "no-hello":
        time.sleep(60)
    run(Still)
