"""What the benchmark scripts read of a process from Linux's /proc: its CPU time, its resident memory,
its child processes (the node's bag writer, Rerun and builder processes)."""

from __future__ import annotations

import os


def _stat(pid: int | str) -> list[str]:
    """The fields of /proc/PID/stat after the command name (state, ppid, ...)."""
    with open(f"/proc/{pid}/stat") as fh:
        return fh.read().rsplit(")", 1)[1].split()


def cpu_seconds(pid: int | str) -> float:
    """User + system CPU of the process so far [s]."""
    fields = _stat(pid)
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rss_mb(pid: int | str) -> float:
    """Resident memory [MB]; NaN for a process that has ended (none left to read)."""
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def children(pid: int) -> list[int]:
    """The live child processes of ``pid``."""
    out = []
    for entry in filter(str.isdigit, os.listdir("/proc")):
        try:
            if int(_stat(entry)[1]) == pid:
                out.append(int(entry))
        except (OSError, IndexError, ValueError):  # gone meanwhile
            continue
    return out
