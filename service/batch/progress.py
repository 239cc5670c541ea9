"""The batch's progress: a tqdm bar on a terminal, plain lines elsewhere."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


class Progress:
    """Progress of the scenes a run renders (the skipped ones are counted once, up front): a
    tqdm bar on a terminal; elsewhere (logs, CI) plain lines, about one per tenth of the run.
    Rate and ETA come from the renders seen so far, from the first one's end on, so that the
    workers' start-up does not inflate the first estimate."""

    def __init__(self, total: int, skipped: int, stream: TextIO = sys.stderr) -> None:
        self.total = total
        self.skipped = skipped
        self.todo = total - skipped
        self.stream = stream
        self.done = self.failed = 0
        self.t_first: float | None = None
        self.tty = stream.isatty()
        self._printed = -1
        self.bar: Any = None
        if self.tty and self.todo:
            from tqdm import tqdm

            self.bar = tqdm(
                total=self.todo, file=stream, unit="scene", desc="rendering", dynamic_ncols=True
            )
        if skipped:
            self._write(f"{skipped} of {total} scenes already done: skipped")

    def _write(self, line: str) -> None:
        if self.bar is not None:
            self.bar.write(line, file=self.stream)
        else:
            self.stream.write(line + "\n")
            self.stream.flush()

    def update(self, record: dict[str, Any]) -> None:
        if record["status"] == "done":
            self.done += 1
        else:
            self.failed += 1
        if self.t_first is None:
            self.t_first = time.perf_counter()
        if self.bar is not None:
            self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update(1)
            return
        n = self.done + self.failed
        step = max(1, self.todo // 10)
        if n // step != self._printed or n == self.todo:
            self._printed = n // step
            self._line()

    def rate(self) -> float | None:
        """Scenes a second over the renders after the first, None before there are two."""
        n = self.done + self.failed
        if self.t_first is None or n < 2:
            return None
        elapsed = time.perf_counter() - self.t_first
        return (n - 1) / elapsed if elapsed > 0 else None

    def _line(self) -> None:
        n = self.done + self.failed
        width = 30
        filled = int(width * n / self.todo) if self.todo else width
        rate = self.rate()
        eta = f"{(self.todo - n) / rate:.0f}s" if rate else "?"
        speed = f"{rate:.1f} scenes/s" if rate else "? scenes/s"
        self._write(
            f"[{'#' * filled}{'.' * (width - filled)}] {n}/{self.todo} done {self.done}, "
            f"failed {self.failed}, skipped {self.skipped}, {speed}, ETA {eta}"
        )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.todo and self._printed < 0:
            self._line()
