"""Cached repeats: a strong entity tag for every render answer and an in-memory cache of
recent answers within a byte budget (TOONLIT_ANSWER_CACHE_BYTES; 0 turns the cache off, the
tags stay). Outputs are deterministic, so an answer is a function of what the tag hashes: the
resolved scene (after validation, with every default filled in), the uploaded mesh's bytes,
the answer's media type and the renderer's identity (toonlit's version, the GL renderer, the
PNG mode, the ubershader switch)."""

from __future__ import annotations

import hashlib
import sys
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from importlib import metadata

from schemas import scene as doc


def _version() -> str:
    try:
        return metadata.version("toonlit")
    except metadata.PackageNotFoundError:  # run from a source tree that was never installed
        return "source"


VERSION = _version()


def entity_tag(document: doc.Scene, glb: bytes | None, answer: str, identity: str) -> str:
    """The strong ETag of a render answer, quoted as HTTP writes it."""
    h = hashlib.sha256()
    for part in (
        identity.encode(),
        answer.encode(),
        document.model_dump_json().encode(),
        b"" if glb is None else hashlib.sha256(glb).digest(),
    ):
        h.update(len(part).to_bytes(8, "big"))
        h.update(part)
    return f'"{h.hexdigest()[:40]}"'


def identity(gl_renderer: str, png_mode: str, ubershader: bool) -> str:
    return f"toonlit {VERSION}; {gl_renderer}; png {png_mode}; ubershader {ubershader}"


def none_match(header: str | None, tag: str) -> bool:
    """If-None-Match holds `tag` (or is *): RFC 9110's weak comparison, as that header asks."""
    if header is None:
        return False
    if header.strip() == "*":
        return False  # the route answers 412 for it (RFC 9110: a POST's false condition)
    opaque = tag.removeprefix("W/")
    return any(t.strip().removeprefix("W/") == opaque for t in header.split(","))


# the entry object (56 bytes), its tag (a 42-character str, 91) and the OrderedDict's link
ENTRY_OVERHEAD = 200


@dataclass(frozen=True)
class Cached:
    content: bytes
    media_type: str
    headers: dict[str, str] = field(default_factory=dict)

    @property
    def size(self) -> int:
        """What the entry holds, measured: the content and headers as Python objects, the
        entry itself, its tag and the cache's link to it. (A flat 256 bytes of bookkeeping
        counted 194k tiny answers as 64 MiB when they held 146.)"""
        # header names are the same few strings in every entry: only the values are its own
        headers = sys.getsizeof(self.headers) + sum(map(sys.getsizeof, self.headers.values()))
        return sys.getsizeof(self.content) + headers + ENTRY_OVERHEAD


class AnswerCache:
    """Recent answers by entity tag, least recently used dropped first, within `budget`
    bytes; an answer larger than the whole budget is never kept."""

    def __init__(self, budget: int) -> None:
        self.budget = budget
        self.bytes = 0
        self._entries: OrderedDict[str, Cached] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, tag: str) -> Cached | None:
        with self._lock:
            entry = self._entries.get(tag)
            if entry is not None:
                self._entries.move_to_end(tag)
            return entry

    def put(self, tag: str, entry: Cached) -> None:
        if entry.size > self.budget:
            return
        with self._lock:
            old = self._entries.pop(tag, None)
            if old is not None:
                self.bytes -= old.size
            self._entries[tag] = entry
            self.bytes += entry.size
            while self.bytes > self.budget:
                _, dropped = self._entries.popitem(last=False)
                self.bytes -= dropped.size
