"""`harness.reference:ThresholdNode` — a minimal DUT shipped with the rig to smoke-test a set-up, in-process or as
its own process (`python -m harness.reference --bus hub`). It uses only `buscontract`, like a real DUT: a plain
threshold on one signal (its level, its deviation from the first sample, or its rate), constant actuator commands,
contact events, and the heartbeat echoing each SYNC."""
from __future__ import annotations

import math
from typing import Any

import can

from buscontract.codec import CodecError, codecs_for
from buscontract.contract import ContractError
from buscontract.e2e import E2EChecker, E2ESender
from buscontract.dutprocess import run_dut_process
from buscontract.events import ContactEvent, EventEncoder, detector_ids
from buscontract.frames import ERROR, codec_flags, frame_io
from buscontract.sync import SyncConvention

MODES = ("level", "deviation", "rate")
#: What the node must be told about the robot: its contract (a buscontract key: a packaged name or a .dbc path),
#: the watched signal and the command it sends. The rest has defaults.
REQUIRED = ("contract", "message", "signal", "detector", "command_message", "command")
DEFAULTS: dict[str, Any] = {"mode": "deviation", "threshold": 1.0, "refractory": 0.2}


class ConfigError(ValueError):
    """A node configuration that does not fit the bus contract (names the key)."""


class ThresholdNode:
    """A contact event whenever |x| (level), |x − x₀| (deviation) or |Δx/Δt| (rate) of one signal exceeds
    `threshold`, at most once per `refractory` seconds; only frames whose counter and checksum pass are used."""

    version = (0, 1, 0)

    def __init__(self, bus: can.BusABC, diag: can.BusABC | None = None, preset: str | None = None,
                 config: dict[str, Any] | None = None):
        self.bus = bus
        self._send_frame, self._drain_frames = frame_io(bus)   # the frame-level API, or adapters over python-can
        self.config = {**DEFAULTS, **(config or {})}
        unknown = set(self.config) - set(DEFAULTS) - set(REQUIRED)
        if unknown:
            raise ConfigError(f"ThresholdNode: unknown config key(s) {', '.join(sorted(unknown))}")
        missing = [key for key in REQUIRED if key not in self.config]
        if missing:
            raise ConfigError(f"ThresholdNode: config needs {', '.join(missing)}")
        cfg = self.config
        for key in ("contract", "message", "signal", "detector", "command_message", "mode"):
            if not isinstance(cfg[key], str):
                raise ConfigError(f"ThresholdNode: config.{key} = {cfg[key]!r} is not a name")
        for key in ("threshold", "refractory"):
            value = cfg[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
                raise ConfigError(f"ThresholdNode: config.{key} = {value!r} is not a finite number >= 0")
        try:
            codecs = codecs_for(cfg["contract"])
        except ContractError as error:
            raise ConfigError(f"ThresholdNode: config.contract: {error}") from None
        for key in ("message", "command_message"):
            if cfg[key] not in codecs:
                raise ConfigError(f"ThresholdNode: config.{key} = {cfg[key]!r} is not in the contract "
                                  f"{cfg['contract']!r}")
        if cfg["mode"] not in MODES:
            raise ConfigError(f"ThresholdNode: config.mode = {cfg['mode']!r} is not one of {', '.join(MODES)}")
        if cfg["detector"] not in detector_ids(cfg["contract"]):
            raise ConfigError(f"ThresholdNode: config.detector = {cfg['detector']!r} is not a contract detector id")
        self.codec = codecs[cfg["message"]]
        self.signal_index = self.codec.index(cfg["signal"])
        self.checker = E2EChecker(self.codec)
        self.command = E2ESender(codecs[cfg["command_message"]])
        try:   # the constant command must encode (its length, types and ranges), as every step will send it
            E2ESender(self.command.codec).encode(cfg["command"])
        except (CodecError, TypeError, ValueError) as error:
            raise ConfigError(f"ThresholdNode: config.command = {cfg['command']!r}: {error}") from None
        self.events = EventEncoder(cfg["contract"])
        self.flags = {codec.frame_id: codec_flags(codec) for codec in codecs.values()}   # as its DBC says
        self.sync = SyncConvention.for_robot(cfg["contract"])
        self.last_sync = None
        self.first: float | None = None
        self.previous: tuple[int, float] | None = None
        self.last_event_ns: int | None = None
        self.value = 0.0
        self.rejected = 0

    def step(self, now_ns: int) -> None:
        for arbitration_id, flags, data in self._drain_frames():
            if not flags & ERROR:
                self._receive(arbitration_id, data)
        self._send(self.command.codec.frame_id,
                   self.command.encode(self.config["command"]))
        if self.last_sync is not None:
            self._send(self.sync.heartbeat.frame_id, self.sync.ready_heartbeat(self.last_sync.counter, True, False))

    def _receive(self, arbitration_id: int, data: bytes) -> None:
        if arbitration_id == self.sync.sync.frame_id:
            self.last_sync = self.sync.decode_sync(data)
        elif arbitration_id == self.codec.frame_id:
            check = self.checker.check(data)
            if not check.usable:
                self.rejected += 1
                return
            value = float(self.codec.decode(data)[self.signal_index])
            if not math.isnan(value) and self.last_sync is not None:
                self._detect(self.last_sync.time_ns, value)

    def _detect(self, t_ns: int, value: float) -> None:
        mode = self.config["mode"]
        if self.first is None:
            self.first = value
        if mode == "level":
            self.value = abs(value)
        elif mode == "deviation":
            self.value = abs(value - self.first)
        elif self.previous is not None and t_ns > self.previous[0]:
            self.value = abs(value - self.previous[1]) / ((t_ns - self.previous[0]) * 1e-9)
        self.previous = (t_ns, value)
        refractory = round(self.config["refractory"] * 1e9)
        if self.value > self.config["threshold"] and (self.last_event_ns is None
                                                      or t_ns - self.last_event_ns >= refractory):
            self.last_event_ns = t_ns
            event = ContactEvent(self.config["detector"], t_ns, self.value, (0.0, 0.0, 0.0))
            for frame_id, data in self.events.event(event):
                self._send(frame_id, data)

    def _send(self, frame_id: int, data: bytes) -> None:
        self._send_frame(frame_id, data, self.flags[frame_id])


def _contract(config: dict[str, Any]) -> str:
    """The contract key the node is told to speak (config.contract); required, as the node requires it."""
    if not isinstance(config.get("contract"), str):
        raise ConfigError("ThresholdNode: config needs contract (a packaged contract name or a .dbc path)")
    return config["contract"]


def main(argv: list[str] | None = None) -> int:
    return run_dut_process("python -m harness.reference", __doc__,
                           lambda stepper, args, config: ThresholdNode(stepper, config=config), argv=argv,
                           contract=_contract)


if __name__ == "__main__":
    raise SystemExit(main())
