"""The rig's CAN layer: the in-process lockstep bus with its timing model, fault confinement, bus faults,
recording/replay, and the `riglockstep` python-can interface onto a named network (plugin.py, registry.py)."""
