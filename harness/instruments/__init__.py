"""Instruments beside the bus, read over serial (a force gauge: its sensor model, emulator and driver)."""
