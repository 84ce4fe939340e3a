"""Backends: the only code that knows the hardware (or its stand-in); the loop sees SI samples."""
