"""rig: control and acquisition of a structural-dynamics test rig with dry-friction joints."""

__version__ = "0.1.0"
