"""Virtual time on the rig's side of the bus: python-can timestamps (Unix seconds) of virtual nanoseconds since
2000-01-01 (the contract's epoch, buscontract.sync) and back, to the microsecond a float at ~1e9 s resolves."""
from __future__ import annotations

from buscontract.sync import NS_PER_SECOND, ns_to_unix, unix_to_ns

NS_PER_S = NS_PER_SECOND
timestamp_of = ns_to_unix
virtual_ns_of = unix_to_ns
