"""The node hierarchy: world matrices by depth-first traversal of the default scene, with an
animation's pose applied, and the per-instance matrices of EXT_mesh_gpu_instancing."""

from __future__ import annotations

from typing import Any

import numpy as np

from renderer.errors import MeshError, SceneError
from renderer.gltf.animation import Pose
from renderer.gltf.container import Gltf, Loc, as_array, as_object, is_index, numbers
from renderer.mesh import F64

INSTANCING = "EXT_mesh_gpu_instancing"


class Hierarchy:
    """The nodes of one document under one pose: the scene's traversal order, and the world
    matrix of any node (skins name joints that need not lie under the mesh's node)."""

    def __init__(self, g: Gltf, pose: Pose | None = None, scene: int | None = None) -> None:
        self.g = g
        self.pose = pose or Pose()
        self.scene = scene  # which of the file's scenes (None: its `scene`, else scene 0)
        self._world: dict[int, F64] = {}
        self._parent: dict[int, int] | None = None
        self._index: dict[int, int] = {}  # node -> its place in walk()'s order
        self._worlds: F64 = np.zeros((0, 4, 4))

    def local(self, i: int) -> F64:
        node = self.g.item("nodes", i)
        return local_matrix(node, self.g.loc("nodes", i), self.pose.trs.get(i))

    def walk(self) -> tuple[list[int], F64]:
        """The scene's nodes in traversal order (depth first, in the order the scene lists
        them) and their world matrices, (M, 4, 4). glTF nodes form trees (section 3.5.1): a
        node reached twice, through a cycle or two parents, is refused, which also bounds the
        walk by the node count. The local matrices are built as arrays and composed a tree
        level at a time (one stacked matmul a level, the same products bit for bit as one by
        one): a 15,000-node file is placed in a fraction of the time a node-by-node walk took."""
        g = self.g
        nodes = g.items("nodes")
        order: list[int] = []
        parent: list[int] = []  # position in `order` of each node's parent, -1 for roots
        depth: list[int] = []
        seen: set[int] = set()
        stack = [(r, -1, 0) for r in reversed(self._roots())]
        while stack:
            i, up, d = stack.pop()
            if d > 64:
                raise MeshError("node hierarchy deeper than 64", g.loc("nodes"))
            node = nodes[i] if type(i) is int and 0 <= i < len(nodes) else None
            if type(node) is not dict:
                node = g.item("nodes", i)  # names what is wrong
            if i in seen:
                raise MeshError(
                    f"nodes[{i}] is reached twice (a cycle, or two parents): glTF nodes form trees",
                    g.loc("nodes", i),
                )
            seen.add(i)
            here = len(order)
            order.append(i)
            parent.append(up)
            depth.append(d)
            kids = node.get("children")
            if kids is not None:
                for c in reversed(as_array(kids, g.loc("nodes", i, "children"))):
                    stack.append((c, here, d + 1))
        self._index = {n: k for k, n in enumerate(order)}
        local = self._locals([nodes[i] for i in order], order)
        world = np.empty_like(local)
        ups = np.asarray(parent, dtype=np.int64)
        levels = np.asarray(depth, dtype=np.int64)
        for d in range(int(levels.max()) + 1 if order else 0):
            at = np.flatnonzero(levels == d)
            above = np.broadcast_to(np.eye(4), local[at].shape) if d == 0 else world[ups[at]]
            world[at] = np.matmul(above, local[at])
        self._worlds = world
        return order, world

    def _roots(self) -> list[Any]:
        g = self.g
        scenes = g.items("scenes")
        if self.scene is not None:
            if self.scene >= len(scenes):
                raise SceneError(
                    ("mesh", "scene"),
                    f"the model has {len(scenes)} scene(s); there is no scene {self.scene}",
                )
            s = self.scene
        elif scenes:
            s = g.doc.get("scene", 0)
        else:
            nodes = g.items("nodes")
            children: set[Any] = set()
            for i, n in enumerate(nodes):
                kids = as_object(n, g.loc("nodes", i)).get("children", [])
                children.update(
                    c for c in as_array(kids, g.loc("nodes", i, "children")) if isinstance(c, int)
                )
            return [i for i in range(len(nodes)) if i not in children]
        return as_array(g.item("scenes", s).get("nodes", []), g.loc("scenes", s, "nodes"))

    def _locals(self, nodes: list[dict[str, Any]], order: list[int]) -> F64:
        """(M, 4, 4) local matrices of these nodes, by local_matrix's formulas as arrays."""
        g = self.g
        m = len(nodes)
        t = np.zeros((m, 3))
        q = np.zeros((m, 4))
        q[:, 3] = 1.0
        s = np.ones((m, 3))
        turned = np.zeros(m, dtype=bool)  # a rotation or scale: the full formula
        given: dict[str, tuple[list[int], list[Any]]] = {
            k: ([], []) for k in ("translation", "rotation", "scale", "matrix")
        }
        for k, node in enumerate(nodes):
            for key in node.keys() & _PLACING:
                rows, values = given[key]
                rows.append(k)
                values.append(node[key])
        for key, width, out in (("translation", 3, t), ("rotation", 4, q), ("scale", 3, s)):
            rows, values = given[key]
            if rows:
                out[rows] = _numbers_at(values, width, rows, order, key, g)
                if key != "translation":
                    turned[rows] = True
        for i, trs in self.pose.trs.items():
            at = self._index.get(i)
            if at is None:
                continue  # an animated node outside the scene's trees
            for key, out in (("translation", t), ("rotation", q), ("scale", s)):
                if key in trs:
                    out[at] = trs[key]
                    turned[at] |= key != "translation"
        local = np.zeros((m, 4, 4))
        local[:, 0, 0] = local[:, 1, 1] = local[:, 2, 2] = 1.0
        if turned.any():
            local[turned, :3, :3] = _rotations(q[turned]) * s[turned][:, None, :]
        local[:, :3, 3] = t
        local[:, 3, 3] = 1.0
        rows, values = given["matrix"]
        if rows:
            # a matrix wins over TRS and over the animation (column-major)
            local[rows] = (
                _numbers_at(values, 16, rows, order, "matrix", g)
                .reshape(-1, 4, 4)
                .transpose(0, 2, 1)
            )
        return local

    def world(self, i: int, loc: Loc) -> F64:
        """Any node's world matrix, through its parents (a joint outside the scene's trees
        included)."""
        g = self.g
        if not is_index(i, len(g.items("nodes"))):
            raise MeshError(f"names a missing node {i!r}", loc)
        if i in self._index:
            known: F64 = self._worlds[self._index[i]]
            return known
        if i in self._world:
            return self._world[i]
        if self._parent is None:
            self._parent = {}
            for p, n in enumerate(g.items("nodes")):
                kids = as_object(n, g.loc("nodes", p)).get("children", [])
                for c in as_array(kids, g.loc("nodes", p, "children")):
                    if isinstance(c, int) and c in self._parent:
                        raise MeshError(
                            f"nodes[{c}] has two parents: glTF nodes form trees", g.loc("nodes", c)
                        )
                    if isinstance(c, int):
                        self._parent[c] = p
        chain = [i]
        while chain[-1] in self._parent and not self._known(chain[-1]):
            chain.append(self._parent[chain[-1]])
            if len(chain) > 66:
                raise MeshError("node hierarchy deeper than 64 (or a cycle)", g.loc("nodes"))
        top = chain[-1]
        world = self._worlds[self._index[top]] if top in self._index else self._world.get(top)
        if world is None:
            world = self._world[top] = self.local(top)
        for n in reversed(chain[:-1]):
            world = self._world[n] = world @ self.local(n)
        return world

    def _known(self, i: int) -> bool:
        return i in self._index or i in self._world

    def instances(self, i: int, node: dict[str, Any], limit: int) -> F64 | None:
        """EXT_mesh_gpu_instancing: (K, 4, 4) local instance matrices (T * R * S), or None.
        The count is checked against `limit` before any matrix is built."""
        g = self.g
        loc = g.loc("nodes", i)
        ext = g.extension(node, INSTANCING, loc)
        if ext is None:
            return None
        eloc = (*loc, "extensions", INSTANCING)
        attrs = as_object(ext.get("attributes", {}), (*eloc, "attributes"))
        count = None
        for name in ("TRANSLATION", "ROTATION", "SCALE"):
            if name in attrs:
                c = g.item("accessors", attrs[name]).get("count")
                if count is not None and c != count:
                    raise MeshError(
                        f"has {c!r} instances but another attribute has {count}",
                        (*eloc, "attributes", name),
                    )
                count = c
        if count is None:
            return None
        if not isinstance(count, int) or count < 0 or count > limit:
            raise MeshError(
                f"has {count!r} instances; the mesh limits allow at most {limit} here", eloc
            )
        t = (
            g.accessor(attrs["TRANSLATION"], types=("VEC3",), use="TRANSLATION")
            if "TRANSLATION" in attrs
            else np.zeros((count, 3))
        )
        q = (
            g.accessor(attrs["ROTATION"], types=("VEC4",), use="ROTATION")
            if "ROTATION" in attrs
            else np.tile([0.0, 0.0, 0.0, 1.0], (count, 1))
        )
        s = (
            g.accessor(attrs["SCALE"], types=("VEC3",), use="SCALE")
            if "SCALE" in attrs
            else np.ones((count, 3))
        )
        out = np.zeros((count, 4, 4))
        out[:, :3, :3] = _rotations(q) * s[:, None, :]
        out[:, :3, 3] = t
        out[:, 3, 3] = 1.0
        return out


_PLACING = frozenset(("translation", "rotation", "scale", "matrix"))
_NUMBER = (int, float)  # not bool: type() is exact


def _numbers_at(
    values: list[Any], width: int, rows: list[int], order: list[int], key: str, g: Gltf
) -> F64:
    """(len(values), width) floats of the nodes' `key` lists, checked at once; where one is not
    `width` finite numbers, numbers() names the first such node."""
    ok = all(
        type(v) is list and len(v) == width and all(type(x) in _NUMBER for x in v) for v in values
    )
    if ok:
        try:
            out = np.array(values, dtype=np.float64)
        except OverflowError:  # an integer beyond any double
            ok = False
        else:
            ok = bool(np.isfinite(out).all())
    if ok:
        return out
    for v, k in zip(values, rows, strict=True):
        numbers(v, width, g.loc("nodes", order[k], key))
    raise AssertionError("numbers() refuses what the fast check refused")


def _rotations(q: F64) -> F64:
    """(K, 3, 3) rotation matrices of (K, 4) quaternions x, y, z, w."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def local_matrix(node: dict[str, Any], loc: Loc, override: dict[str, F64] | None = None) -> F64:
    if "matrix" in node:
        return numbers(node["matrix"], 16, (*loc, "matrix")).reshape(4, 4).T  # column-major
    override = override or {}
    t = override.get("translation")
    if t is None:
        t = numbers(node.get("translation", [0, 0, 0]), 3, (*loc, "translation"))
    q = override.get("rotation")
    if q is None:
        q = numbers(node.get("rotation", [0, 0, 0, 1]), 4, (*loc, "rotation"))
    s = override.get("scale")
    if s is None:
        s = numbers(node.get("scale", [1, 1, 1]), 3, (*loc, "scale"))
    if not ("rotation" in node or "scale" in node or "rotation" in override or "scale" in override):
        # a translation alone (most nodes of a large file): the formula below gives exactly
        # the identity here, so skip it
        m = np.eye(4)
        m[:3, 3] = t
        return m
    x, y, z, w = (float(v) for v in q)
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    m = np.eye(4)
    m[:3, :3] = r * s[None, :]
    m[:3, 3] = t
    return m
