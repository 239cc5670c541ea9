"""The node hierarchy: world matrices by depth-first traversal of the default scene."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from renderer.errors import MeshError
from renderer.gltf.container import Gltf, Loc, as_array, as_object, numbers
from renderer.mesh import F64


def node_order(g: Gltf) -> Iterator[tuple[dict[str, Any], F64]]:
    """Nodes with their world matrices, depth first in the order the scene lists them.
    glTF nodes form trees (section 3.5.1): a node reached twice, through a cycle or two
    parents, is refused, which also bounds the walk by the node count."""
    nodes = g.items("nodes")
    scenes = g.items("scenes")
    if scenes:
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
        world = parent @ _local_matrix(node, g.loc("nodes", i))
        yield node, world
        kids = as_array(node.get("children", []), g.loc("nodes", i, "children"))
        for c in reversed(kids):
            stack.append((c, world, depth + 1))


def _local_matrix(node: dict[str, Any], loc: Loc) -> F64:
    if "matrix" in node:
        return numbers(node["matrix"], 16, (*loc, "matrix")).reshape(4, 4).T  # column-major
    t = numbers(node.get("translation", [0, 0, 0]), 3, (*loc, "translation"))
    x, y, z, w = numbers(node.get("rotation", [0, 0, 0, 1]), 4, (*loc, "rotation"))
    s = numbers(node.get("scale", [1, 1, 1]), 3, (*loc, "scale"))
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
