"""Bus spec strings (`--bus SPEC`): `lockstep`, `hub[:HOST:PORT][/CHANNEL]`, or a python-can `interface:channel`,
each with optional `?bitrate=…&data_bitrate=…&fd=1`, parsed into a frozen BusSpec."""

from __future__ import annotations

import re
from dataclasses import dataclass, replace

import can.interfaces

LOCKSTEP = "lockstep"
HUB = "hub"
PYTHON_CAN = "python-can"
DEFAULT_HUB_HOST = "127.0.0.1"
DEFAULT_HUB_PORT = 29536

HUB_CHANNEL = "can0"        # the hub channel of a robot's main bus (its diagnostics: `diag`)

_CHANNEL = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
_HOSTNAME = re.compile(r"[A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?|\[[0-9A-Fa-f:.]+\]")
_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


@dataclass(frozen=True)
class BusSpec:
    """A parsed bus spec. `kind` is lockstep, hub or python-can; `spec` is the text it came from. A hub spec's
    `channel` is the hub channel it joins (`can0` unless the spec names one: `hub/diag`)."""

    kind: str
    spec: str
    interface: str | None = None
    channel: str | None = None
    host: str | None = None
    port: int | None = None
    bitrate: int | None = None
    data_bitrate: int | None = None
    fd: bool = False

    def python_can_kwargs(self) -> dict[str, object]:
        """Keyword arguments for can.Bus(**kwargs) (python-can specs only)."""
        if self.kind != PYTHON_CAN:
            raise ValueError(f"bus spec {self.spec!r}: not a python-can bus")
        kwargs: dict[str, object] = {"interface": self.interface, "channel": self.channel}
        if self.bitrate is not None:
            kwargs["bitrate"] = self.bitrate
        if self.fd:
            kwargs["fd"] = True
        if self.data_bitrate is not None:
            kwargs["data_bitrate"] = self.data_bitrate
        return kwargs


class _SpecError(ValueError):
    pass


def parse_bus_spec(spec: str) -> BusSpec:
    """Parse a bus spec; a malformed one raises ValueError naming the spec and the reason."""
    try:
        return _parse(spec)
    except _SpecError as error:
        raise ValueError(f"bus spec {spec!r}: {error}") from None


def _parse(spec: str) -> BusSpec:
    if not isinstance(spec, str) or not spec:
        raise _SpecError("empty")
    if spec != spec.strip() or any(c.isspace() for c in spec):
        raise _SpecError("contains whitespace")
    head, has_query, query = spec.partition("?")
    base = _parse_head(head, spec)
    return replace(base, **_parse_options(query)) if has_query else base


def _parse_head(head: str, spec: str) -> BusSpec:
    if head == LOCKSTEP:
        return BusSpec(LOCKSTEP, spec)
    if head == HUB or head.startswith((HUB + ":", HUB + "/")):
        return _parse_hub(head[len(HUB):], spec)
    interface, has_channel, channel = head.partition(":")
    if interface == LOCKSTEP:
        raise _SpecError("lockstep takes no channel")
    if interface not in can.interfaces.VALID_INTERFACES:
        known = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
        raise _SpecError(f"unknown interface {interface!r} (expected lockstep, hub or one of python-can's: {known})")
    if not has_channel or not channel:
        raise _SpecError(f"expected {interface}:CHANNEL")
    return BusSpec(PYTHON_CAN, spec, interface=interface, channel=channel)


def _parse_hub(rest: str, spec: str) -> BusSpec:
    """`[:HOST:PORT][/CHANNEL]` after `hub`."""
    address, has_channel, channel = rest.partition("/")
    if has_channel and not _CHANNEL.fullmatch(channel):
        raise _SpecError(f"bad hub channel {channel!r} (letters, digits, '_', '.', '-'; e.g. hub/diag)")
    host, port = _parse_address(address[1:]) if address else (DEFAULT_HUB_HOST, DEFAULT_HUB_PORT)
    return BusSpec(HUB, spec, channel=channel if has_channel else HUB_CHANNEL, host=host, port=port)


def _parse_address(address: str) -> tuple[str, int]:
    host, has_port, port = address.rpartition(":")
    if not has_port or not host:
        raise _SpecError("expected hub or hub:HOST:PORT (then optionally /CHANNEL)")
    if not _HOSTNAME.fullmatch(host):
        raise _SpecError(f"bad host {host!r}")
    return host.strip("[]"), _parse_int("port", port, 1, 65535)


def _parse_options(query: str) -> dict[str, object]:
    if not query:
        raise _SpecError("nothing after '?'")
    options: dict[str, object] = {}
    for item in query.split("&"):
        key, has_value, value = item.partition("=")
        if not has_value or not key or not value:
            raise _SpecError(f"option {item!r} is not key=value")
        if key in options:
            raise _SpecError(f"option {key!r} given twice")
        options[key] = _parse_option(key, value)
    if options.get("data_bitrate") is not None and not options.get("fd"):
        raise _SpecError("data_bitrate needs fd=1")
    return options


def _parse_option(key: str, value: str) -> object:
    if key in ("bitrate", "data_bitrate"):
        return _parse_int(key, value, 1, 100_000_000)
    if key == "fd":
        if value.lower() in _TRUE:
            return True
        if value.lower() in _FALSE:
            return False
        raise _SpecError(f"fd={value!r}: expected 0 or 1")
    raise _SpecError(f"unknown option {key!r} (expected bitrate, data_bitrate, fd)")


def _parse_int(name: str, text: str, low: int, high: int) -> int:
    if not (text.isascii() and text.isdigit()):
        raise _SpecError(f"{name}={text!r} is not a whole number")
    number = int(text)
    if not low <= number <= high:
        raise _SpecError(f"{name}={number} outside {low}..{high}")
    return number


class BusOpenError(RuntimeError):
    """The bus a spec names cannot be opened (no hub listening, interface missing); one line, names the spec."""


def open_bus(spec: "str | BusSpec", node: str = "node", receive_own_messages: bool = False):
    """A python-can bus for a `hub` or python-can spec (the rig opens `lockstep` itself: it lives inside a run).
    A hub spec opens the `righub` client (buscontract.hubclient) on its channel, with CAN FD if it says `fd=1`."""
    import can

    parsed = parse_bus_spec(spec) if isinstance(spec, str) else spec
    if parsed.kind == LOCKSTEP:
        raise BusOpenError(f"bus spec {parsed.spec!r}: a lockstep bus lives inside a run of the rig")
    try:
        if parsed.kind == HUB:
            from buscontract.hubclient import HubBus, HubConnectError

            try:
                return HubBus(channel=parsed.channel, host=parsed.host, port=parsed.port, fd=parsed.fd,
                              bitrate=parsed.bitrate, data_bitrate=parsed.data_bitrate,
                              receive_own_messages=receive_own_messages)
            except HubConnectError as error:
                raise BusOpenError(f"bus spec {parsed.spec!r}: no hub listens on {parsed.host}:{parsed.port} "
                                   f"({str(error).rsplit(': ', 1)[-1]}); start one with `harness bus hub`") from None
        return can.Bus(receive_own_messages=receive_own_messages, **parsed.python_can_kwargs())
    except (OSError, can.CanError, ImportError) as error:
        raise BusOpenError(f"bus spec {parsed.spec!r}: cannot open it for node {node!r}: {error}") from None
