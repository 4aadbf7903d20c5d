"""A node's end of its role's four iceoryx2 services, opened with the settings of
`schemas::services` (a service only opens when both sides ask for the same), and the one
way to wait on them: spin a little, then block on the event in short slices, checking
that the orchestrator is alive, up to a timeout."""

import ctypes
import time

import iceoryx2 as iox
import numpy as np

from .wire import Command, Reply

# Longest uninterrupted block while waiting, so the liveness check runs often.
POLL = 0.02


class PeerGone(Exception):
    """The orchestrator is no longer alive."""


class Timeout(Exception):
    """A wait ran out."""


def _payload(sample) -> np.ndarray:
    """The sample's [f64] payload as a numpy array over the shared memory (its length from
    the sample's header: the bindings' `Slice` of an f64 payload counts bytes)."""
    n = sample.header.number_of_elements
    return np.ctypeslib.as_array((ctypes.c_double * n).from_address(sample.payload_ptr)) if n else np.empty(0)


class Link:
    """Receives `Command`s on `cosim/<run>/<role>/cmd`, sends `Reply`s on `.../reply`, and
    wakes the orchestrator through `.../reply-ev`."""

    def __init__(self, run: str, role: str, max_len: int, spin: float):
        iox.set_log_level_from_env_or(iox.LogLevel.Error)
        self.spin = spin
        self.orchestrator = f"cosim-{run}-orchestrator"
        self.node = (
            iox.NodeBuilder.new()
            .name(iox.NodeName.new(f"cosim-{run}-{role}"))
            .signal_handling_mode(iox.SignalHandlingMode.Disabled)
            .create(iox.ServiceType.Ipc)
        )

        def data(what, header):
            return (
                self.node.service_builder(iox.ServiceName.new(f"cosim/{run}/{role}/{what}"))
                .publish_subscribe(iox.Slice[ctypes.c_double])
                .user_header(header)
                .max_publishers(1)
                .max_subscribers(1)
                .history_size(0)
                .subscriber_max_buffer_size(4)
                .open_or_create()
            )

        def event(what):
            return (
                self.node.service_builder(iox.ServiceName.new(f"cosim/{run}/{role}/{what}"))
                .event()
                .max_notifiers(1)
                .max_listeners(1)
                .open_or_create()
            )

        self.cmd, self.reply = data("cmd", Command), data("reply", Reply)
        self.reply_ev, cmd_ev = event("reply-ev"), event("cmd-ev")
        self.publisher = (
            self.reply.publisher_builder()
            .initial_max_slice_len(max(max_len, 1))
            .allocation_strategy(iox.AllocationStrategy.PowerOfTwo)
            .max_loaned_samples(2)
            .create()
        )
        self.subscriber = self.cmd.subscriber_builder().buffer_size(4).create()
        self.notifier = self.reply_ev.notifier_builder().create()
        self.listener = cmd_ev.listener_builder().create()

    def close(self):
        """Release the ports (the node goes with the object)."""
        for port in (self.publisher, self.subscriber, self.notifier, self.listener):
            port.delete()

    def orchestrator_alive(self) -> bool:
        """Whether the orchestrator's iceoryx2 node still holds the command service alive."""
        for state in self.cmd.nodes:
            details = getattr(state[0], "details", None)
            if details is not None and details.name.as_str() == self.orchestrator:
                return not isinstance(state, iox.NodeState.Dead)
        return False

    def _check(self, waited: float, timeout: float, what: str):
        if not self.orchestrator_alive():
            raise PeerGone(f"the orchestrator is gone (while waiting for {what})")
        if waited >= timeout:
            raise Timeout(f"nothing from the orchestrator for {waited:.1f} s (waiting for {what})")

    def wait_for_peer(self, timeout: float):
        """Wait until the orchestrator's receiving ports exist: replies sent before are lost."""
        start = time.monotonic()
        while not (
            self.reply.dynamic_config.number_of_subscribers > 0
            and self.reply_ev.dynamic_config.number_of_listeners > 0
        ):
            self._check(time.monotonic() - start, timeout, "the orchestrator to connect")
            time.sleep(0.0002)

    def send(self, header: Reply, payload=()):
        """Send one reply with a payload of f64 values, and wake the orchestrator."""
        values = np.asarray(payload, dtype=np.float64).ravel()
        sample = self.publisher.loan_slice_uninit(len(values))
        ctypes.memmove(sample.user_header_ptr, ctypes.byref(header), ctypes.sizeof(Reply))
        if len(values):
            _payload(sample)[:] = values
        sample.assume_init().send()
        self.notifier.notify()

    def receive(self, timeout: float, what: str = "a command"):
        """The next command and a copy of its payload; raises Timeout or PeerGone."""
        start = time.monotonic()
        next_check = POLL
        while True:
            sample = self.subscriber.receive()
            if sample is not None:
                cmd = Command()
                ctypes.memmove(ctypes.byref(cmd), sample.user_header_ptr, ctypes.sizeof(Command))
                payload = _payload(sample).copy()
                sample.delete()
                return cmd, payload
            waited = time.monotonic() - start
            if waited < self.spin:
                continue
            if waited >= next_check or waited >= timeout:
                self._check(waited, timeout, what)
                next_check = waited + POLL
            try:
                self.listener.timed_wait(iox.Duration.from_secs_f64(min(POLL, max(timeout - waited, 0.0))))
            except iox.ListenerWaitError as e:
                # A signal (the process stopped and continued: Ctrl-Z, then fg) cut the wait
                # short: wait on.
                if "InterruptSignal" not in str(e):
                    raise
