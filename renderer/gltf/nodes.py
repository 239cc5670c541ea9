"""The node hierarchy: world matrices by depth-first traversal of the default scene, with an
animation's pose applied, and the per-instance matrices of EXT_mesh_gpu_instancing."""

from __future__ import annotations

from collections.abc import Iterator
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

    def local(self, i: int) -> F64:
        node = self.g.item("nodes", i)
        return local_matrix(node, self.g.loc("nodes", i), self.pose.trs.get(i))

    def order(self) -> Iterator[tuple[int, dict[str, Any], F64]]:
        """Nodes with their world matrices, depth first in the order the scene lists them.
        glTF nodes form trees (section 3.5.1): a node reached twice, through a cycle or two
        parents, is refused, which also bounds the walk by the node count."""
        g = self.g
        nodes = g.items("nodes")
        scenes = g.items("scenes")
        if self.scene is not None:
            if self.scene >= len(scenes):
                raise SceneError(
                    ("mesh", "scene"),
                    f"the model has {len(scenes)} scene(s); there is no scene {self.scene}",
                )
            s = self.scene
            roots = as_array(g.item("scenes", s).get("nodes", []), g.loc("scenes", s, "nodes"))
        elif scenes:
            s = g.doc.get("scene", 0)
            roots = as_array(g.item("scenes", s).get("nodes", []), g.loc("scenes", s, "nodes"))
        else:
            children: set[Any] = set()
            for i, n in enumerate(nodes):
                kids = as_object(n, g.loc("nodes", i)).get("children", [])
                children.update(
                    c for c in as_array(kids, g.loc("nodes", i, "children")) if isinstance(c, int)
                )
            roots = [i for i in range(len(nodes)) if i not in children]
        seen: set[int] = set()
        stack = [(r, np.eye(4), 0) for r in reversed(roots)]
        while stack:
            i, parent, depth = stack.pop()
            if depth > 64:
                raise MeshError("node hierarchy deeper than 64", g.loc("nodes"))
            node = g.item("nodes", i)
            if i in seen:
                raise MeshError(
                    f"nodes[{i}] is reached twice (a cycle, or two parents): glTF nodes form trees",
                    g.loc("nodes", i),
                )
            seen.add(i)
            world = parent @ self.local(i)
            self._world[i] = world
            yield i, node, world
            kids = as_array(node.get("children", []), g.loc("nodes", i, "children"))
            for c in reversed(kids):
                stack.append((c, world, depth + 1))

    def world(self, i: int, loc: Loc) -> F64:
        """Any node's world matrix, through its parents (a joint outside the scene's trees
        included)."""
        g = self.g
        if not is_index(i, len(g.items("nodes"))):
            raise MeshError(f"names a missing node {i!r}", loc)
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
        while chain[-1] in self._parent and chain[-1] not in self._world:
            chain.append(self._parent[chain[-1]])
            if len(chain) > 66:
                raise MeshError("node hierarchy deeper than 64 (or a cycle)", g.loc("nodes"))
        top = chain[-1]
        world = self._world.get(top)
        if world is None:
            world = self._world[top] = self.local(top)
        for n in reversed(chain[:-1]):
            world = self._world[n] = world @ self.local(n)
        return world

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
