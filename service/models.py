"""The model store (POST /v1/models, `mesh.model`): a .glb uploaded once and rendered by its id
(`sha256:<hex>` of its bytes) without being sent again, least recently used first out within
TOONLIT_MODEL_STORE_BYTES.

Entries are kept per tenant (the API key's identity, or the one open tenant): another tenant's
id is looked up under its own tenant, misses as an unknown id would and in the same way, and
cannot evict more than that tenant's quota. An entry's size is what it holds: the file's bytes
and its one decoded mesh (the last loader options asked for; a request with other options
replaces it), every array and byte string in it counted once. What the store holds is granted by
the process's memory account (renderer.budget.Process) too, and given back when it lets go."""

from __future__ import annotations

import dataclasses
import hashlib
import sys
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from renderer import budget
from renderer.errors import LimitError, MemoryBusy
from renderer.mesh import Mesh

PREFIX = "sha256:"
# what an entry costs beside its bytes: its record and its slots in the dictionaries
ENTRY_OVERHEAD = 512


def model_id(data: bytes) -> str:
    return PREFIX + hashlib.sha256(data).hexdigest()


def held_bytes(value: Any, seen: set[int] | None = None) -> int:
    """What `value` holds in memory: numpy arrays (their own buffers, a view's base once),
    bytes, and the containers and dataclasses around them, each object counted once."""
    seen = set() if seen is None else seen
    if id(value) in seen:
        return 0
    seen.add(id(value))
    if isinstance(value, np.ndarray):
        base = value
        while isinstance(base.base, np.ndarray):
            base = base.base
        if base is not value:
            return held_bytes(base, seen)
        return (
            int(value.nbytes) + sys.getsizeof(value) - (value.nbytes if value.flags.owndata else 0)
        )
    if isinstance(value, bytes | bytearray | str):
        return sys.getsizeof(value)
    if isinstance(value, dict):
        return sys.getsizeof(value) + sum(
            held_bytes(k, seen) + held_bytes(v, seen) for k, v in value.items()
        )
    if isinstance(value, list | tuple | set | frozenset):
        return sys.getsizeof(value) + sum(held_bytes(v, seen) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return sys.getsizeof(value) + sum(
            held_bytes(getattr(value, f.name), seen) for f in dataclasses.fields(value)
        )
    return sys.getsizeof(value)


def mesh_bytes(mesh: Mesh) -> int:
    """What a decoded mesh holds: its arrays, images and records."""
    return held_bytes(mesh)


@dataclass
class Stored:
    data: bytes
    stored_at: float
    options: str | None = None  # the loader options of `mesh`
    mesh: Mesh | None = None
    decoded_bytes: int = 0  # the mesh's
    image_bytes: int = 0  # the decoded images'
    # the model's embedded images decoded (renderer.budget's key: sha256, max size): kept
    # beside the mesh whatever its options, so that no request decodes them again
    images: dict[tuple[bytes, int], Any] = dataclasses.field(default_factory=dict)
    # the sha256 of the kept mesh's image bytes, by id (the bytes object beside it, to be sure)
    digests: dict[int, tuple[bytes, bytes]] = dataclasses.field(default_factory=dict)

    @property
    def size(self) -> int:
        return len(self.data) + self.decoded_bytes + self.image_bytes + ENTRY_OVERHEAD


Key = tuple[str, str]  # (tenant, id)


class ModelStore:
    def __init__(
        self,
        budget_bytes: int,
        memory: budget.Process | None = None,
        tenant_bytes: int | None = None,
    ) -> None:
        self.budget = budget_bytes
        # one tenant's share: the whole store unless told (the service gives a share when
        # several API keys share it, so that one key cannot evict everyone's models)
        self.tenant_budget = (
            budget_bytes if tenant_bytes is None else min(tenant_bytes, budget_bytes)
        )
        self.memory = memory
        self.bytes = 0
        self.decodes = 0  # meshes decoded for stored models (a test counts them)
        self._models: OrderedDict[Key, Stored] = OrderedDict()
        self._tenant_bytes: dict[str, int] = {}
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._models)

    def tenant_usage(self, tenant: str) -> int:
        with self._lock:
            return self._tenant_bytes.get(tenant, 0)

    def put(self, tenant: str, data: bytes) -> str:
        """Stores the bytes (a .glb already checked by the caller) for `tenant`; returns its id.
        LimitError when it is larger than the tenant's share; MemoryBusy when the process has
        no room for it now."""
        ident = model_id(data)
        key = (tenant, ident)
        size = len(data) + ENTRY_OVERHEAD
        if size > self.tenant_budget:
            raise LimitError(
                ("mesh",),
                f"the model has {len(data):,} bytes; one tenant's share of the model store is "
                f"{self.tenant_budget:,} (TOONLIT_MODEL_STORE_BYTES, "
                "TOONLIT_MODEL_STORE_TENANT_BYTES)",
            )
        with self._lock:
            if key in self._models:
                self._models.move_to_end(key)
                return ident
            # room in the tenant's share first (its own least recently used go), then in the
            # store, then in the process
            self._evict(lambda k: k[0] == tenant, tenant_room=size, tenant=tenant)
            self._evict(lambda k: True, room=size)
            self._take(size, "storing the model")
            self._models[key] = Stored(data, time.time())
            self._add(tenant, size)
        return ident

    def get(self, tenant: str, ident: str) -> bytes | None:
        with self._lock:
            entry = self._models.get((tenant, ident))
            if entry is None:
                return None
            self._models.move_to_end((tenant, ident))
            return entry.data

    def info(self, tenant: str, ident: str) -> dict[str, Any] | None:
        """What GET /v1/models/{id} answers: the id, its bytes, what its decoded mesh holds."""
        with self._lock:
            entry = self._models.get((tenant, ident))
            if entry is None:
                return None
            return {
                "id": ident,
                "bytes": len(entry.data),
                "decoded_bytes": entry.decoded_bytes + entry.image_bytes,
                "stored_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(entry.stored_at)),
            }

    def delete(self, tenant: str, ident: str) -> bool:
        with self._lock:
            entry = self._models.pop((tenant, ident), None)
            if entry is None:
                return False
            self._drop(tenant, entry)
            return True

    def mesh(self, tenant: str, ident: str, options: str, decode: Any) -> Mesh | None:
        """The mesh of a stored model under the loader's `options` (a canonical string): kept
        from an earlier request with the same options, else `decode(data)` now and kept in the
        place of the one before, within the budgets. None when the model is not stored (any
        more)."""
        key = (tenant, ident)
        with self._lock:
            entry = self._models.get(key)
            if entry is None:
                return None
            self._models.move_to_end(key)
            if entry.options == options and entry.mesh is not None:
                return entry.mesh
            data = entry.data
        mesh: Mesh = decode(data)
        size = mesh_bytes(mesh)
        with self._lock:
            self.decodes += 1
            entry = self._models.get(key)
            if entry is None or size > self.tenant_budget // 2:
                return mesh
            # one decoded mesh a model: the new one replaces the old
            self._forget_mesh(tenant, entry)
            self._evict(lambda k: k[0] == tenant and k != key, tenant_room=size, tenant=tenant)
            self._evict(lambda k: k != key, room=size)
            if self._tenant_bytes.get(tenant, 0) + size > self.tenant_budget:
                return mesh
            if self.bytes + size > self.budget:
                return mesh
            try:
                self._take(size, "keeping the decoded model")
            except (MemoryBusy, LimitError):
                return mesh  # served, not kept
            entry.mesh, entry.options, entry.decoded_bytes = mesh, options, size
            self._add(tenant, size)
        return mesh

    def images(
        self, tenant: str, ident: str
    ) -> tuple[dict[tuple[bytes, int], Any], dict[int, tuple[bytes, bytes]]]:
        """The stored model's images decoded so far (renderer.budget keys), and the digests of
        its kept mesh's image bytes (Budget.seed_images)."""
        with self._lock:
            entry = self._models.get((tenant, ident))
            if entry is None:
                return {}, {}
            return dict(entry.images), dict(entry.digests)

    def keep_images(
        self,
        tenant: str,
        ident: str,
        embedded: tuple[bytes, ...],
        decoded: dict[tuple[bytes, int], Any],
    ) -> None:
        """Keeps the decoded pixels of the model's own `embedded` images among `decoded` (a
        request's), within the tenant's and the store's budgets; a request's other images
        (a ramp's PNG) are not the model's and are not kept."""
        import hashlib

        key = (tenant, ident)
        with self._lock:
            entry = self._models.get(key)
            if entry is None:
                return
            known = entry.digests
        digests = {
            id(data): known.get(id(data)) or (data, hashlib.sha256(data).digest())
            for data in embedded
            if data
        }
        own = {d for _, d in digests.values()}
        with self._lock:
            entry = self._models.get(key)
            if entry is None:
                return
            if entry.mesh is not None and entry.mesh.images is embedded:
                entry.digests = digests  # the kept mesh's own bytes
            for k, pixels in decoded.items():
                if k[0] not in own or k in entry.images:
                    continue
                size = int(getattr(pixels, "nbytes", 0))
                if self._tenant_bytes.get(tenant, 0) + size > self.tenant_budget:
                    continue
                if self.bytes + size > self.budget:
                    continue
                try:
                    self._take(size, "keeping the model's decoded image")
                except (MemoryBusy, LimitError):
                    continue
                entry.images[k] = pixels
                entry.image_bytes += size
                self._add(tenant, size)

    # ---------------------------------------------------------------- under the lock

    def _take(self, nbytes: int, what: str) -> None:
        if self.memory is not None:
            self.memory.take(nbytes, ("mesh",), what)

    def _add(self, tenant: str, nbytes: int) -> None:
        self.bytes += nbytes
        self._tenant_bytes[tenant] = self._tenant_bytes.get(tenant, 0) + nbytes

    def _sub(self, tenant: str, nbytes: int) -> None:
        self.bytes -= nbytes
        left = self._tenant_bytes.get(tenant, 0) - nbytes
        if left > 0:
            self._tenant_bytes[tenant] = left
        else:
            self._tenant_bytes.pop(tenant, None)
        if self.memory is not None:
            self.memory.give_back(nbytes)

    def _forget_mesh(self, tenant: str, entry: Stored) -> None:
        """The decoded mesh let go (its images serve any options, and stay)."""
        if entry.mesh is not None:
            self._sub(tenant, entry.decoded_bytes)
        entry.mesh, entry.options, entry.decoded_bytes = None, None, 0
        entry.digests = {}

    def _drop(self, tenant: str, entry: Stored) -> None:
        self._forget_mesh(tenant, entry)
        if entry.images:
            self._sub(tenant, entry.image_bytes)
        entry.images, entry.image_bytes = {}, 0
        self._sub(tenant, len(entry.data) + ENTRY_OVERHEAD)

    def _evict(
        self,
        which: Any,
        room: int = 0,
        tenant_room: int = 0,
        tenant: str | None = None,
    ) -> None:
        """Least recently used first among the entries `which` picks, until `room` more bytes
        fit the store (or `tenant_room` more fit the tenant's share): a decoded mesh goes before
        its model."""
        for key in list(self._models):
            owner = key[0] if tenant is None else tenant
            over_store = room and self.bytes + room > self.budget
            over_tenant = tenant_room and (
                self._tenant_bytes.get(owner, 0) + tenant_room > self.tenant_budget
            )
            if not over_store and not over_tenant:
                return
            if not which(key):
                continue
            entry = self._models.pop(key)
            self._drop(key[0], entry)
