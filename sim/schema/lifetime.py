"""A child process that ends with its parent (Linux): the emulator (`python -m sim.ethercat
--parent PID`) and `rig acquire`'s worker processes, which must not outlive the campaign however
it ends (SIGKILL included).
"""

from __future__ import annotations

import ctypes
import os
import signal

__all__ = ["end_with_parent"]

_PR_SET_PDEATHSIG = 1   # prctl(2)


def end_with_parent(pid: int, signum: int = signal.SIGTERM) -> None:
    """Have the kernel send `signum` to this process when its parent ends (PR_SET_PDEATHSIG).

    `pid` must be that parent, still alive: checked after the prctl, so that a parent that ended
    before it is caught (the signal would never come). Raises OSError if the prctl fails,
    ValueError if `pid` is not (or no longer) the parent."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, signum) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != pid:
        raise ValueError(f"expected the parent process, found parent {os.getppid()} (process "
                         f"{pid} has ended or is not the parent)")
