"""A small Prometheus text-format registry: counters, gauges and histograms with labels."""

from __future__ import annotations

import threading
from collections import defaultdict
from collections.abc import Callable

BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0)


def _labels(labels: dict[str, str]) -> str:
    if not labels:
        return ""
    inner = ",".join(f'{k}="{v}"' for k, v in sorted(labels.items()))
    return "{" + inner + "}"


class Metrics:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.counters: dict[str, dict[tuple[tuple[str, str], ...], float]] = defaultdict(dict)
        self.histograms: dict[str, dict[tuple[tuple[str, str], ...], list[float]]] = defaultdict(
            dict
        )
        self.gauges: dict[str, Callable[[], float]] = {}
        self.help: dict[str, str] = {}

    def inc(self, name: str, help: str, amount: float = 1.0, **labels: str) -> None:
        key = tuple(sorted(labels.items()))
        with self._lock:
            self.help[name] = help
            self.counters[name][key] = self.counters[name].get(key, 0.0) + amount

    def observe(self, name: str, help: str, value: float, **labels: str) -> None:
        key = tuple(sorted(labels.items()))
        with self._lock:
            self.help[name] = help
            h = self.histograms[name].setdefault(key, [0.0] * (len(BUCKETS) + 2))
            for i, bound in enumerate(BUCKETS):
                if value <= bound:
                    h[i] += 1
            h[-2] += 1  # count
            h[-1] += value  # sum

    def gauge(self, name: str, help: str, fn: Callable[[], float]) -> None:
        self.help[name] = help
        self.gauges[name] = fn

    def render(self) -> str:
        out: list[str] = []
        with self._lock:
            for name, series in sorted(self.counters.items()):
                out += [f"# HELP {name} {self.help[name]}", f"# TYPE {name} counter"]
                for key, v in sorted(series.items()):
                    out.append(f"{name}{_labels(dict(key))} {v:g}")
            for hname, hseries in sorted(self.histograms.items()):
                out += [f"# HELP {hname} {self.help[hname]}", f"# TYPE {hname} histogram"]
                for key, h in sorted(hseries.items()):
                    labels = dict(key)
                    for i, bound in enumerate(BUCKETS):
                        out.append(
                            f"{hname}_bucket{_labels({**labels, 'le': f'{bound:g}'})} {h[i]:g}"
                        )
                    out.append(f"{hname}_bucket{_labels({**labels, 'le': '+Inf'})} {h[-2]:g}")
                    out.append(f"{hname}_count{_labels(labels)} {h[-2]:g}")
                    out.append(f"{hname}_sum{_labels(labels)} {h[-1]:.6f}")
        for name, fn in sorted(self.gauges.items()):
            out += [f"# HELP {name} {self.help[name]}", f"# TYPE {name} gauge", f"{name} {fn():g}"]
        return "\n".join(out) + "\n"
