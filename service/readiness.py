"""Starting `toonlit serve` on a free port and waiting for it to answer /readyz.

Standard library only: the container smoke test imports it on the host, where the project's
dependencies need not be installed.
"""

from __future__ import annotations

import json
import socket
import subprocess
import time
import urllib.request
from typing import Any


def free_port() -> int:
    """A loopback port nothing listens on at the moment of asking."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def wait_ready(
    url: str, proc: subprocess.Popen[Any], timeout: float, interval: float = 0.2
) -> dict[str, Any] | None:
    """Poll GET {url}/readyz until it answers 200 and return its JSON body; None when the
    server process exits first or `timeout` seconds pass."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen(url + "/readyz", timeout=2) as r:
                if r.status == 200:
                    body: dict[str, Any] = json.loads(r.read())
                    return body
        except OSError:  # refused while starting, or 503 until the GL context has drawn
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            return None
        time.sleep(interval)
