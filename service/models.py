"""The content-addressed model store (POST /v1/models, `mesh.model`): a .glb uploaded once and
rendered by its id (`sha256:<hex>` of its bytes) without being sent again, least recently used
first out within TOONLIT_MODEL_STORE_BYTES; the meshes decoded from a stored model are kept
beside it (by the loader's options), so that a second request skips the decode."""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

from renderer.mesh import Mesh

PREFIX = "sha256:"


def model_id(data: bytes) -> str:
    return PREFIX + hashlib.sha256(data).hexdigest()


def mesh_bytes(mesh: Mesh) -> int:
    """What a decoded mesh holds: its arrays."""
    total = 0
    for value in vars(mesh).values():
        if hasattr(value, "nbytes"):
            total += int(value.nbytes)
    return total + sum(len(b) for b in mesh.images)


@dataclass
class Stored:
    data: bytes
    meshes: dict[str, Mesh] = field(default_factory=dict)  # by the loader's options
    decoded_bytes: int = 0

    @property
    def size(self) -> int:
        return len(self.data) + self.decoded_bytes


class ModelStore:
    def __init__(self, budget: int) -> None:
        self.budget = budget
        self.bytes = 0
        self.decodes = 0  # meshes decoded for stored models (a test counts them)
        self._models: OrderedDict[str, Stored] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._models)

    def put(self, data: bytes) -> str:
        """Stores the bytes (a .glb already checked by the caller); returns its id."""
        ident = model_id(data)
        with self._lock:
            if ident in self._models:
                self._models.move_to_end(ident)
                return ident
            self._models[ident] = Stored(data)
            self.bytes += len(data)
            self._evict(keep=ident)
        return ident

    def get(self, ident: str) -> bytes | None:
        with self._lock:
            entry = self._models.get(ident)
            if entry is None:
                return None
            self._models.move_to_end(ident)
            return entry.data

    def mesh(self, ident: str, options: str, decode: Any) -> Mesh | None:
        """The mesh of a stored model under the loader's `options` (a canonical string):
        kept from an earlier request, else `decode(data)` now and kept within the budget.
        None when the model is not stored (any more)."""
        with self._lock:
            entry = self._models.get(ident)
            if entry is None:
                return None
            self._models.move_to_end(ident)
            kept = entry.meshes.get(options)
            data = entry.data
        if kept is not None:
            return kept
        mesh: Mesh = decode(data)
        size = mesh_bytes(mesh)
        with self._lock:
            self.decodes += 1
            entry = self._models.get(ident)
            if entry is not None and options not in entry.meshes and size <= self.budget // 2:
                entry.meshes[options] = mesh
                entry.decoded_bytes += size
                self.bytes += size
                self._evict(keep=ident)
        return mesh

    def _evict(self, keep: str) -> None:
        """Least recently used first, the decoded meshes of the kept model before the model."""
        while self.bytes > self.budget and self._models:
            oldest = next(iter(self._models))
            if oldest == keep:
                entry = self._models[keep]
                if entry.meshes:  # drop what was decoded, keep the model itself
                    self.bytes -= entry.decoded_bytes
                    entry.meshes.clear()
                    entry.decoded_bytes = 0
                if len(self._models) == 1 or self.bytes <= self.budget:
                    break
                self._models.move_to_end(keep)
                continue
            dropped = self._models.pop(oldest)
            self.bytes -= dropped.size
