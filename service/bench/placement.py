"""`toonlit bench placement`: placing a large glTF node tree (issue 26's goal: a legal
15,000-node file placed in at most 0.3 s). The file is built here: 15,000 nodes, each a
translation of one shared triangle mesh with normals, as an instanced scene exported without
EXT_mesh_gpu_instancing looks; and its twin whose every node also turns by its own rotation
(each node its own normal matrix)."""

from __future__ import annotations

import base64
import gc
import json
import platform
import statistics
import time
from typing import Any

import numpy as np

NODES = 15_000
GOAL_S = 0.3


def _document(nodes: int) -> dict[str, Any]:
    tri = np.array([[0, 0, 0], [0.5, 0, 0], [0, 0.5, 0]], dtype=np.float32)
    nor = np.array([[0.0, 0.0, 1.0]] * 3, dtype=np.float32)
    blob = tri.tobytes() + nor.tobytes()
    return {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 36}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [0.5, 0.5, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"},
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}}]}],
        "nodes": [{"mesh": 0, "translation": [float(i % 125), float(i // 125), 0.0]} for i in range(nodes)],
        "scenes": [{"nodes": list(range(nodes))}],
        "scene": 0,
    }  # fmt: skip


def run(repeat: int) -> dict[str, Any]:
    from renderer import gltf
    from renderer.mesh import MeshLimits

    doc = json.loads(json.dumps(_document(NODES)))
    turned = json.loads(json.dumps(doc))
    rng = np.random.default_rng(0)
    for node in turned["nodes"]:
        q = rng.normal(size=4)
        node["rotation"] = (q / np.linalg.norm(q)).tolist()
    limits = MeshLimits(max_vertices=3 * NODES, max_triangles=NODES)
    medians = {}
    for name, d in (("translated", doc), ("turned", turned)):
        times = []
        for _ in range(repeat + 1):  # the first warms the imports and caches
            gc.collect()  # each run from a swept heap: the last one's garbage is not its cost
            t0 = time.perf_counter()
            mesh = gltf.from_gltf(d, limits=limits)
            times.append(time.perf_counter() - t0)
        medians[name] = statistics.median(times[1:])
    return {
        "benchmark": "placement",
        "machine": f"{platform.machine()}, {platform.python_implementation()} {platform.python_version()}",
        "nodes": NODES,
        "vertices": mesh.vertex_count,
        "median_s": medians["translated"],
        "turned_median_s": medians["turned"],
        "runs": repeat,
        "goal_s": GOAL_S,
    }


def format_report(r: dict[str, Any]) -> str:
    return (
        f"toonlit bench placement ({r['machine']})\n"
        f"  a {r['nodes']}-node glTF file ({r['vertices']} vertices) placed in "
        f"{r['median_s']:.3f} s, median of {r['runs']} runs (goal <= {r['goal_s']} s)\n"
        f"  the same with every node turned by its own rotation: {r['turned_median_s']:.3f} s"
    )
