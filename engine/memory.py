"""The process's peak resident memory, for cost reports and benchmarks."""

from __future__ import annotations

import os
import resource
from pathlib import Path


def peak_resident_bytes() -> int:
    """Peak resident set size of this process (bytes).

    On Linux this is VmHWM of /proc/self/status, the high-water mark of this process's
    own memory. `getrusage(...).ru_maxrss` is not: exec carries the parent's peak over
    into the child, so a run started from a large process (a test session) would report
    that process's memory. Elsewhere, ru_maxrss (kilobytes on Linux, bytes on macOS).
    """
    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak) if peak > 1 << 32 else int(peak) * 1024


def physical_memory_bytes() -> int | None:
    """The memory this process may use at most: the machine's physical memory, or its
    control group's limit (cgroup v2 memory.max, or v1 memory.limit_in_bytes) where that is
    lower; None if unknown."""
    try:
        memory = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        memory = None
    for limit_file in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(limit_file).read_text().strip()
        except OSError:
            continue
        if text.isdigit():  # "max" (v2) or a huge number (v1) when there is no limit
            memory = int(text) if memory is None else min(memory, int(text))
    return memory


def gigabytes(nbytes: float) -> str:
    return f"{nbytes / 1e9:.3g} GB"
