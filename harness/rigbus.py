"""The rig's side of the bus for one run: either the in-process lockstep bus (each rig node its own endpoint, a
monitor that sees everything, the `diag` channel beside it) or an external bus (the hub or a real interface)
shared by all rig nodes through one connection, with frames recorded in virtual time, a join (the DUT process
announces itself before SYNC 0) and a wait for the DUT's heartbeat. The runner drives both the same way."""
from __future__ import annotations

import time
from collections import deque
from typing import Callable, Sequence

import can

from buscontract.busspec import HUB, open_bus, parse_bus_spec
from buscontract.frames import Frame, FrameEndpoint, message_frame
from buscontract.sync import ANNOUNCE_PERIOD, DutVersion, SyncConvention
from harness.bus.direct import DirectChannel
from harness.bus.faults import BuiltFaults, SenderFault
from harness.bus.network import LockstepNetwork, compiled_refusal
from harness.bus.vtime import timestamp_of

RIG_NODES = ("plant", "operator", "sync")
WALL_STAMP_TRUST_NS = 1_000_000_000   # a receive stamp more than 1 s old (or in the future) is another clock's
JOIN_LINGER = 1.5          # announcement periods the join listens on after the first Version (for a second DUT)


class DutError(RuntimeError):
    """The external DUT cannot take part in the run (the reason names the bus)."""


class DutTimeout(DutError):
    """No DUT joined the bus in time, or the DUT did not answer a SYNC with its heartbeat in time."""


class DutRefused(DutError):
    """The DUT that joined speaks another major version of the bus contract."""


class DutConflict(DutError):
    """A second DUT answers on the bus: a SYNC echoed twice, or another DUT's Version after the join."""


class BusLost(RuntimeError):
    """The external bus went away during the run (the hub closed the connection or the interface failed)."""


class LockstepRig:
    """All nodes in this process on one LockstepNetwork (timing model, faults) plus the direct `diag` channel."""

    external = False

    def __init__(self, bitrate: int, data_bitrate: int | None, exact_stuffing: bool, faults: BuiltFaults,
                 listeners: list, with_dut: bool, reference_bus: bool = False):
        #: why the main bus runs the Python model, or None: it runs compiled (harness/kernel/bus.c)
        self.python_bus_reason = "the run asked for the Python reference path" if reference_bus else \
            compiled_refusal(faults.send, faults.wire, faults.floods, exact_stuffing) or _log_refusal(listeners)
        self.network = LockstepNetwork(bitrate=bitrate, data_bitrate=data_bitrate, exact_stuffing=exact_stuffing,
                                       send_faults=faults.send, wire_faults=faults.wire, floods=faults.floods,
                                       compiled=self.python_bus_reason is None)
        self.diag = DirectChannel(channel=2)
        for listener in listeners:
            self.network.listeners.append(listener)
            self.diag.listeners.append(listener)
        self.buses = {name: self.network.attach(name) for name in RIG_NODES}
        self.monitor = self.network.attach("monitor")
        self.diag_monitor = self.diag.attach("monitor")
        self.dut_bus = self.network.attach("dut") if with_dut else None
        self.dut_diag = self.diag.attach("dut") if with_dut else None

    def advance(self, t_ns: int) -> None:
        self.network.advance(t_ns)
        self.diag.now_ns = t_ns

    def observed_frames(self) -> tuple[list[Frame], list[Frame]]:
        """Every frame the monitor saw since the last call: (main bus, diag channel)."""
        return self.monitor.drain_frames(), self.diag_monitor.drain_frames()

    def wait_for_heartbeat(self, counter: int, t_ns: int) -> None:
        """In process the DUT steps in the runner's own thread: nothing to wait for."""

    def pace(self, clock: Callable[[], int]) -> None:
        """Real time: the lockstep bus keeps its virtual timing model, whose log stays in virtual time."""

    def idle(self, seconds: float) -> None:
        """Real time, before a step's deadline: nothing arrives from outside, so sleep."""
        time.sleep(seconds)

    def close(self) -> None:
        self.network.close()
        self.diag.close()


def _log_refusal(listeners: list) -> str | None:
    """Why these listeners keep the bus in Python (the compiled bus logs into BLF recorders only), or None."""
    from harness import _blf

    for listener in listeners:
        if not isinstance(getattr(listener, "_writer", None), _blf.BlfWriter):
            return "the CAN log is not BLF (the compiled bus writes BLF only)"
    return None


class QueuedEndpoint(FrameEndpoint, can.BusABC):
    """A node's endpoint whose receive side is a queue something else fills (`rx`); a subclass says where sends go."""

    def __init__(self, name: str, channel_info: str):
        self.name = name
        self.rx: deque[can.Message] = deque()
        self.channel_info = channel_info
        super().__init__(channel=name)

    def _recv_internal(self, timeout):
        return (self.rx.popleft() if self.rx else None), False

    def drain(self) -> list[can.Message]:
        messages = list(self.rx)
        self.rx.clear()
        return messages


class _SharedEndpoint(QueuedEndpoint):
    """One rig node's view of the shared external connection: sends go out (and into the log at virtual time);
    receives come from the demultiplexer."""

    def __init__(self, name: str, rig: "ExternalRig"):
        self._rig = rig
        super().__init__(name, f"external:{name}")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._rig.send(msg, self.name)


class ExternalRig:
    """The rig on the hub or a real interface: one connection for all rig nodes; the DUT is another process (or
    a real controller). Frames are logged at the virtual time the rig sends or receives them. `contract` is the
    contract key of the bus (a packaged contract's name or a main-bus DBC path)."""

    external = True

    def __init__(self, spec: str, contract: str, listeners: list, heartbeat_timeout: float,
                 join_timeout: float | None = None, dut_command: str | None = None,
                 faults: Sequence[SenderFault] = ()):
        self.spec = spec
        self.contract = contract
        self.dut_command = dut_command     # how to start the plan's DUT (named when none joins)
        self.convention = SyncConvention.for_robot(contract)
        parsed = parse_bus_spec(spec)
        self.where = f"the hub at {parsed.host}:{parsed.port}" if parsed.kind == HUB else f"the bus {spec}"
        self.connection = open_bus(spec, "rig")
        self.listeners: list[Callable[[can.Message], None]] = list(listeners)
        self.timeout = heartbeat_timeout
        self.join_timeout = heartbeat_timeout if join_timeout is None else join_timeout
        self.now_ns = 0
        self.buses = {name: _SharedEndpoint(name, self) for name in RIG_NODES}
        self._observed: list[can.Message] = []
        self.dut_bus = self.dut_diag = None
        self.last_heartbeat: int | None = None
        self.dut_version: DutVersion | None = None     # from the Version frame the DUT joined with
        self.versions: list[DutVersion] = []            # every distinct Version seen (two DUTs: two, if they differ)
        self._awaited: int | None = None                # the counter of the last SYNC sent, until it is echoed
        self._sent_sync: int | None = None              # the counter of the latest SYNC sent
        self._clock: Callable[[], int] | None = None    # real time: the run's clock [ns], which stamps the log
        self.faults = list(faults)                      # the plan's frame faults: on the rig's sends, and in its
                                                        # receiver for what arrives (the node is "dut")

    def send(self, message: can.Message, node: str = "rig") -> None:
        for sent in self._faulted(node, message):
            try:
                self.connection.send(sent)
            except can.CanError as error:
                raise self._lost(error) from None
            if sent.arbitration_id == self.convention.sync.frame_id and not sent.is_error_frame:
                self._awaited = self._sent_sync = self.convention.decode_sync(bytes(sent.data)).counter
            self._log(sent)

    def _faulted(self, node: str, message: can.Message) -> list[can.Message]:
        """The frames the plan's faults leave of one frame `node` sends (or, as "dut", the rig receives)."""
        frames = [message]
        for fault in self.faults:
            frames = [out for frame in frames for out, _ in fault.on_send(node, frame, self.now_ns)]
        return frames

    def _recv(self, timeout: float) -> can.Message | None:
        try:
            return self.connection.recv(timeout)
        except can.CanError as error:
            raise self._lost(error) from None

    def _lost(self, error: Exception) -> BusLost:
        return BusLost(f"{self.where} closed the connection (t = {self.now_ns / 1e9:.3f} s): {error}")

    def _log(self, message: can.Message, received: bool = False) -> None:
        now_ns = self.now_ns if self._clock is None else self._run_time(message if received else None)
        stamped = can.Message(timestamp=timestamp_of(now_ns), arbitration_id=message.arbitration_id,
                              is_extended_id=message.is_extended_id, is_error_frame=message.is_error_frame,
                              dlc=message.dlc, data=message.data, is_fd=message.is_fd,
                              bitrate_switch=message.bitrate_switch,
                              error_state_indicator=message.error_state_indicator, channel=1, check=False)
        for listener in self.listeners:
            listener(stamped)

    def _run_time(self, received: can.Message | None) -> int:
        """Real time: when a frame was on the wire, in ns since step 0's deadline. A received frame keeps the time
        its interface stamped it with (the hub's, a kernel's or an adapter's receive time on the wall clock) when
        that stamp is plausible, so the log does not charge the DUT with the rig's own step; else it is now."""
        now = self._clock()
        if received is not None and received.timestamp:
            stamped = round(received.timestamp * 1e9) - self._wall_offset_ns
            if now - WALL_STAMP_TRUST_NS <= stamped <= now:
                now = stamped
        return max(0, now)

    def _route(self, message: can.Message) -> None:
        """A frame from the bus: logged as the wire carried it and checked for the join and the lockstep step (a
        second DUT, the echoing heartbeat); what the plan's faults in the rig's receiver leave of it then reaches
        the plant side and the rig's monitor (events, the watchdog)."""
        self._log(message, received=True)
        self._check(message)
        for received in self._faulted("dut", message) if self.faults else (message,):
            self.buses["plant"].rx.append(received)
            self._observed.append(received)

    def _check(self, message: can.Message) -> None:
        if message.is_error_frame:
            return
        if message.arbitration_id == self.convention.heartbeat.frame_id:
            heartbeat = self.convention.decode_heartbeat(bytes(message.data))
            if heartbeat.ready:   # a not-ready heartbeat is the DUT's announcement: it closes no step
                # in real time an echo may come after the next SYNC went out: there a second DUT shows as the
                # latest SYNC echoed twice (a frozen echo of an older one is the watchdog's); lockstep knows the
                # one counter it waits for
                counter = heartbeat.sync_counter
                twice = counter == self.last_heartbeat == self._sent_sync
                if (self.paced and twice) or (counter != self._awaited and not self.paced):
                    # one DUT echoes each SYNC once, before the rig sends the next: this echo is a second DUT's
                    raise DutConflict(self._conflict(
                        f"SYNC counter {counter} was echoed twice" if counter == self.last_heartbeat else
                        f"a heartbeat echoed SYNC counter {counter}, which the rig was not waiting for"))
                self._awaited = None
                self.last_heartbeat = heartbeat.sync_counter
        elif message.arbitration_id == self.convention.version.frame_id:
            version = self.convention.decode_version(bytes(message.data))
            if version not in self.versions:
                self.versions.append(version)
            if self.dut_version is not None and version != self.dut_version:
                raise DutConflict(self._conflict("another DUT announced itself"))

    def _conflict(self, what: str) -> str:
        joined = self.dut_version
        others = [v for v in self.versions if v != joined]
        second = f"version {_describe(others[0])}" if others else "no Version other than the first seen"
        first = f"version {_describe(joined)}" if joined is not None else "not announced"
        return (f"two DUTs answer on {self.spec}: {what} (t = {self.now_ns / 1e9:.3f} s): the DUT that joined "
                f"({first}) and a second one ({second}); stop one of them")

    def join(self) -> DutVersion:
        """Before SYNC 0: wait for the DUT to announce itself (its Version frame, which a DUT process repeats until
        its first SYNC) and check that it speaks this contract's major version; the DUT's version."""
        version_id = self.convention.version.frame_id
        deadline = time.monotonic() + self.join_timeout
        while self.dut_version is None:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                start = (f"`{self.dut_command}`" if self.dut_command else
                         f"`python -m <module of the plan's [dut] node> --bus {self.spec}` with the plan's "
                         f"`--preset NAME` and `--config JSON`")
                raise DutTimeout(f"no DUT joined {self.spec} within {self.join_timeout:g} s (none announced its "
                                 f"Version): start the DUT on that bus, before the rig or just after it, as {start}")
            message = self._recv(min(remaining, 0.05))
            if message is None:
                continue
            self._route(message)
            if message.arbitration_id == version_id and not message.is_error_frame:
                self.dut_version = self.convention.decode_version(bytes(message.data))
        ours, theirs = self.convention.contract_version, self.dut_version.contract
        if theirs is not None and theirs[0] != ours[0]:
            raise DutRefused(f"the DUT on {self.spec} speaks bus contract {theirs[0]}.{theirs[1]}, this rig's "
                             f"contract {self.contract!r} is {ours[0]}.{ours[1]}: the major versions must match")
        # one more announcement period: every DUT announcing on the bus is heard (another's Version ends the run)
        linger = time.monotonic() + JOIN_LINGER * ANNOUNCE_PERIOD
        while (remaining := linger - time.monotonic()) > 0:
            message = self._recv(min(remaining, 0.05))
            if message is not None:
                self._route(message)
        return self.dut_version

    def advance(self, t_ns: int) -> None:
        self.now_ns = t_ns
        while (message := self._recv(0.0)) is not None:
            self._route(message)

    @property
    def paced(self) -> bool:
        """Real time: SYNC goes out on time and nobody waits."""
        return self._clock is not None

    def pace(self, clock: Callable[[], int]) -> None:
        """Real time from now: frames are stamped by `clock` (ns since step 0's deadline) as they are sent or
        arrive, and no step waits for the DUT's heartbeat."""
        self._clock = clock
        self._wall_offset_ns = time.time_ns() - clock()

    def idle(self, seconds: float) -> None:
        """Real time, before a step's deadline: receive (and stamp) what arrives, for at most `seconds`."""
        message = self._recv(seconds)
        if message is not None:
            self._route(message)

    def wait_for_heartbeat(self, counter: int, t_ns: int) -> None:
        """Block until the DUT echoes SYNC `counter`; every frame that arrives meanwhile is routed. In real time
        nothing blocks: what has arrived is routed and the step goes on."""
        self.now_ns = t_ns
        if self.paced:
            self.advance(t_ns)
            return
        deadline = time.monotonic() + self.timeout
        while self.last_heartbeat != counter:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise DutTimeout(f"the DUT on {self.spec} did not echo SYNC counter {counter} within "
                                 f"{self.timeout:g} s (t = {t_ns / 1e9:.3f} s)")
            message = self._recv(min(remaining, 0.05))
            if message is not None:
                self._route(message)

    def observed_frames(self) -> tuple[list[Frame], list[Frame]]:
        """Every frame routed since the last call: (main bus, diag channel = channel 2)."""
        observed, self._observed = self._observed, []
        return ([message_frame(m) for m in observed if m.channel != 2],
                [message_frame(m) for m in observed if m.channel == 2])

    def close(self) -> None:
        self.connection.shutdown()
        for bus in self.buses.values():
            bus.shutdown()


def _describe(version: DutVersion) -> str:
    contract = f", contract {version.contract_text}" if version.contract_text is not None else ""
    return f"{version.software_text}{contract}"
