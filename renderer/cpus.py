"""How many cores this process may really use: the affinity mask, and the cgroup's CPU quota.

`os.cpu_count()` counts the node's cores: a batch pod limited to 2 CPUs on a 16-core node started
8 workers and used 1,959 MiB of its 2 GiB limit. Kubernetes (and Docker's `--cpus`) set the limit
as a CFS quota: cgroup v2's `cpu.max` ("quota period", or "max"), cgroup v1's
`cpu.cfs_quota_us` and `cpu.cfs_period_us`. The quota is rounded up to whole cores.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

CGROUP = Path("/sys/fs/cgroup")


def _quota(root: Path) -> float | None:
    """The CPU quota in cores, or None where there is none (or none to read)."""
    try:
        fields = (root / "cpu.max").read_text().split()
        if fields and fields[0] != "max":
            return int(fields[0]) / int(fields[1] if len(fields) > 1 else 100_000)
        return None
    except (OSError, ValueError, ZeroDivisionError):
        pass
    try:  # cgroup v1
        quota = int((root / "cpu" / "cpu.cfs_quota_us").read_text())
        period = int((root / "cpu" / "cpu.cfs_period_us").read_text())
        return quota / period if quota > 0 and period > 0 else None
    except (OSError, ValueError):
        return None


def usable_cpus(cgroup: Path = CGROUP) -> int:
    """Cores this process may use: the affinity mask's, capped by the CPU quota."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        cores = os.cpu_count() or 1
    quota = _quota(cgroup)
    if quota is not None:
        cores = min(cores, max(1, math.ceil(quota)))
    return max(1, cores)
