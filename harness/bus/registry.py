"""Live lockstep networks by name, so python-can's `riglockstep` interface can attach a node to one: a
LockstepNetwork created with a name registers itself and unregisters on close (or when it is garbage-collected)."""
from __future__ import annotations

import threading
import weakref
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from harness.bus.network import LockstepNetwork

_lock = threading.Lock()
_networks: "weakref.WeakValueDictionary[str, LockstepNetwork]" = weakref.WeakValueDictionary()


def register(name: str, network: "LockstepNetwork") -> None:
    """Make `network` reachable as `name`; ValueError if another live network has that name."""
    if not isinstance(name, str) or not name or any(c.isspace() for c in name):
        raise ValueError(f"lockstep network name {name!r}: a non-empty string without spaces")
    with _lock:
        other = _networks.get(name)
        if other is not None and other is not network:
            raise ValueError(f"a lockstep network named {name!r} already exists (close it first)")
        _networks[name] = network


def unregister(name: str, network: "LockstepNetwork") -> None:
    with _lock:
        if _networks.get(name) is network:
            del _networks[name]


def lookup(name: str) -> "LockstepNetwork":
    """The live network registered as `name`; LookupError naming the live ones otherwise."""
    with _lock:
        network = _networks.get(name)
        live = sorted(_networks.keys())
    if network is None:
        raise LookupError(f"no live lockstep network named {name!r} in this process "
                          f"(live: {', '.join(map(repr, live)) or 'none'}); create it with LockstepNetwork(name=…)")
    return network


def names() -> list[str]:
    with _lock:
        return sorted(_networks.keys())
