"""Which shard renders which scene: a stable hash of its id, and `--shard I/N` or a Kubernetes
Indexed Job's JOB_COMPLETION_INDEX / JOB_COMPLETIONS."""

from __future__ import annotations

import hashlib
import os


def shard_of(task_id: str, count: int) -> int:
    """A stable assignment of a scene to one of `count` shards (by a hash of its id)."""
    return int(hashlib.sha256(task_id.encode()).hexdigest()[:12], 16) % count


def parse_shard(text: str | None, environ: dict[str, str] | None = None) -> tuple[int, int]:
    """`--shard I/N` (I counts from 0 to N-1), or a Kubernetes Indexed Job's
    JOB_COMPLETION_INDEX / JOB_COMPLETIONS (the same convention)."""
    env = os.environ if environ is None else environ
    if text is None and "JOB_COMPLETION_INDEX" in env and "JOB_COMPLETIONS" in env:
        text = f"{env['JOB_COMPLETION_INDEX']}/{env['JOB_COMPLETIONS']}"
    if text is None:
        return 0, 1
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise ValueError(f"shard must be I/N, got {text!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise ValueError(
            f"shard {i}/{n}: shards count from 0, as a Kubernetes Indexed Job's "
            f"JOB_COMPLETION_INDEX does: I is 0 to {max(n - 1, 0)} for N = {n}"
        )
    return i, n
