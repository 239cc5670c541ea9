"""One sample of a glTF animation (glTF 2.0 section 3.11): node translation, rotation, scale
and morph weights at a given time, interpolated as the sampler says (STEP, LINEAR with slerp for
rotations, CUBICSPLINE), the time clamped to the animation's range with a warning."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from renderer import budget
from renderer.errors import MeshError, SceneError
from renderer.gltf.container import Gltf, Loc, as_array, as_object, is_index
from renderer.mesh import F64

PATHS = {"translation": 3, "rotation": 4, "scale": 3}


@dataclass
class Pose:
    """Animated node properties, overriding the file's: TRS parts by node, weights by node."""

    trs: dict[int, dict[str, F64]] = field(default_factory=dict)
    weights: dict[int, F64] = field(default_factory=dict)


def _slerp(q0: F64, q1: F64, s: float) -> F64:
    d = float(np.dot(q0, q1))
    if d < 0.0:  # the shorter way round
        q1, d = -q1, -d
    if d > 0.9995:  # nearly parallel: lerp, normalised below
        out = q0 + s * (q1 - q0)
    else:
        theta = math.acos(min(d, 1.0))
        out = (math.sin((1 - s) * theta) * q0 + math.sin(s * theta) * q1) / math.sin(theta)
    n = float(np.linalg.norm(out))
    return out / n if n > 0 else out


def _interpolate(times: F64, values: F64, interpolation: str, t: float, path: str) -> F64:
    """values: (keys, width), or (keys, 3, width) for CUBICSPLINE (in-tangent, value,
    out-tangent)."""
    cubic = interpolation == "CUBICSPLINE"
    key_values: F64 = values[:, 1] if cubic else values
    if t <= times[0] or len(times) == 1:
        first: F64 = key_values[0].copy()
        return first
    if t >= times[-1]:
        last: F64 = key_values[-1].copy()
        return last
    k = int(np.searchsorted(times, t, side="right")) - 1
    t0, t1 = float(times[k]), float(times[k + 1])
    dt = t1 - t0
    s = (t - t0) / dt
    if interpolation == "STEP":
        step: F64 = key_values[k].copy()
        return step
    if interpolation == "LINEAR":
        if path == "rotation":
            return _slerp(key_values[k], key_values[k + 1], s)
        out: F64 = (1 - s) * key_values[k] + s * key_values[k + 1]
        return out
    # CUBICSPLINE (glTF 2.0 Appendix C): Hermite with tangents scaled by the key interval
    v0, b0 = values[k, 1], values[k, 2]
    v1, a1 = values[k + 1, 1], values[k + 1, 0]
    s2, s3 = s * s, s * s * s
    hermite: F64 = (
        (2 * s3 - 3 * s2 + 1) * v0
        + (s3 - 2 * s2 + s) * dt * b0
        + (-2 * s3 + 3 * s2) * v1
        + (s3 - s2) * dt * a1
    )
    if path == "rotation":
        n = float(np.linalg.norm(hermite))
        if n > 0:
            unit: F64 = hermite / n
            return unit
    return hermite


def _animation(g: Gltf, index: int) -> tuple[dict[str, Any], Loc]:
    """Animation `index` and its location, or the scene's error naming animation.index."""
    animations = g.items("animations")
    if not is_index(index, len(animations)):
        raise SceneError(
            ("animation", "index"),
            f"the model has {len(animations)} animation(s); there is no animation {index}",
        )
    loc = g.loc("animations", index)
    return as_object(animations[index], loc), loc


def sample(g: Gltf, index: int, time: float, warnings: list[str]) -> Pose:
    anim, loc = _animation(g, index)
    samplers = as_array(anim.get("samplers", []), (*loc, "samplers"))
    channels = as_array(anim.get("channels", []), (*loc, "channels"))
    # the range of every input the channels use: the animation's range
    inputs: dict[int, F64] = {}
    for s_i, smp in enumerate(samplers):
        smp = as_object(smp, (*loc, "samplers", s_i))
        times = g.accessor(smp.get("input"), types=("SCALAR",), use="animation input").reshape(-1)
        if times.size == 0:
            raise MeshError("animation input has no keys", (*loc, "samplers", s_i, "input"))
        if np.any(np.diff(times) <= 0):
            raise MeshError(
                "animation input times must increase strictly", (*loc, "samplers", s_i, "input")
            )
        inputs[s_i] = times
    if not inputs:
        raise MeshError("animation has no samplers", (*loc, "samplers"))
    start = min(float(t[0]) for t in inputs.values())
    end = max(float(t[-1]) for t in inputs.values())
    if time < start or time > end:
        clamped = min(max(time, start), end)
        warnings.append(
            f"animation {index} runs from {start:g} to {end:g} s; time {time:g} was clamped to "
            f"{clamped:g}"
        )
        time = clamped
    pose = Pose()
    outputs: dict[int, F64] = {}
    for c_i, ch in enumerate(channels):
        cloc = (*loc, "channels", c_i)
        ch = as_object(ch, cloc)
        target = as_object(ch.get("target"), (*cloc, "target"))
        path = target.get("path")
        node = target.get("node")
        if node is None:
            continue  # glTF: a channel without a node is ignored (an extension may target it)
        if not is_index(node, len(g.items("nodes"))):
            raise MeshError(f"names a missing node {node!r}", (*cloc, "target", "node"))
        which = ch.get("sampler")
        if not is_index(which, len(samplers)):
            raise MeshError(f"names a missing sampler {which!r}", (*cloc, "sampler"))
        s_i = which
        smp = samplers[s_i]
        interpolation = smp.get("interpolation", "LINEAR")
        if interpolation not in ("STEP", "LINEAR", "CUBICSPLINE"):
            raise MeshError(
                f"unknown interpolation {interpolation!r}",
                (*loc, "samplers", s_i, "interpolation"),
            )
        times = inputs[s_i]
        per_key = 3 if interpolation == "CUBICSPLINE" else 1
        if path == "weights":
            # the width is the target's morph target count: the output's count is checked
            # against it before a value is read (an output of 12M elements with no data
            # took 92 MiB a channel)
            width = _morph_targets(g, node)
            if width == 0:
                warnings.append(
                    f"animation {index} channel {c_i}: nodes[{node}] has no morph targets; "
                    "its weights are not applied"
                )
                continue
            kind = "SCALAR"
        elif isinstance(path, str) and path in PATHS:  # a list or object is no path
            width = PATHS[path]
            kind = "VEC4" if path == "rotation" else "VEC3"
        else:
            warnings.append(f"animation {index} channel {c_i}: path {path!r} is not applied")
            continue
        oloc = (*loc, "samplers", s_i, "output")
        out_acc = g.item("accessors", smp.get("output"))
        elements = times.size * per_key * (width if path == "weights" else 1)
        if out_acc.get("count") != elements:
            raise MeshError(
                f"output has {out_acc.get('count')!r} elements; {times.size} keys of "
                f"{interpolation}{f' x {width} morph targets' if path == 'weights' else ''} "
                f"need {elements}",
                oloc,
            )
        budget.current().check_time("sampling the animation")
        if s_i not in outputs:  # channels may share a sampler: read its output once
            outputs[s_i] = g.accessor(smp.get("output"), types=(kind,), use=f"{path} output")
        flat = outputs[s_i].reshape(-1)
        values = flat.reshape(times.size, 3, width) if per_key == 3 else flat.reshape(-1, width)
        value = _interpolate(times, values, interpolation, time, path)
        if path == "weights":
            pose.weights[node] = value
        else:
            nd = g.item("nodes", node)
            if "matrix" in nd:
                warnings.append(
                    f"animation {index} targets nodes[{node}].{path}, but that node has a matrix "
                    "(glTF forbids animating it): not applied"
                )
                continue
            pose.trs.setdefault(node, {})[path] = value
    return pose


def _morph_targets(g: Gltf, node: int) -> int:
    """The morph target count of a node's mesh (its primitives share it), or 0."""
    nd = g.item("nodes", node)
    if not is_index(nd.get("mesh"), len(g.items("meshes"))):
        return 0
    prims = g.item("meshes", nd["mesh"]).get("primitives")
    counts = [
        len(p["targets"])
        for p in (prims if isinstance(prims, list) else [])
        if isinstance(p, dict) and isinstance(p.get("targets"), list)
    ]
    return max(counts, default=0)


def time_range(g: Gltf, index: int) -> tuple[float, float]:
    """The first and last key time over the samplers of animation `index` (glTF 2.0 section
    3.11: an animation runs over the union of its inputs)."""
    anim, loc = _animation(g, index)
    samplers = as_array(anim.get("samplers", []), (*loc, "samplers"))
    starts, ends = [], []
    for s_i, smp in enumerate(samplers):
        smp = as_object(smp, (*loc, "samplers", s_i))
        times = g.accessor(smp.get("input"), types=("SCALAR",), use="animation input").reshape(-1)
        if times.size:
            starts.append(float(times[0]))
            ends.append(float(times[-1]))
    if not starts:
        raise MeshError("animation has no samplers", (*loc, "samplers"))
    return min(starts), max(ends)


def root_node(g: Gltf, pose: Pose) -> int | None:
    """The animation's root for `in_place`: of the nodes whose translation it drives, the one
    nearest the scene's root (fewest ancestors; the first in node order on a tie). A walk's
    root motion lives there (the skin's root joint, or the node above it)."""
    parent = _parents(g)

    def depth(i: int) -> int:
        d = 0
        while i in parent and d <= 64:
            i, d = parent[i], d + 1
        return d

    moved = sorted(i for i, trs in pose.trs.items() if "translation" in trs)
    return min(moved, key=depth) if moved else None


def hold_root(g: Gltf, pose: Pose, start: Pose, warnings: list[str]) -> None:
    """Removes root motion (animation.in_place): the root's origin keeps, in the world, the
    horizontal position (glTF's x and z, +y up) it has in `start`, the pose at the first sampled
    time; its world height, a jump or a bob, is kept as animated. The parents' transforms count:
    a root joint under a rotated parent (Blender's Z-up armature turned to glTF's Y-up) moves in
    the world's plane along local axes that are not x and z."""
    from renderer.gltf.nodes import Hierarchy

    root = root_node(g, pose)
    if root is None or root not in start.trs or "translation" not in start.trs[root]:
        warnings.append("animation.in_place: the animation moves no node's translation")
        return
    parent = _parents(g).get(root)

    def parent_world(p: Pose) -> F64:
        if parent is None:
            return np.eye(4)
        return Hierarchy(g, p).world(parent, g.loc("nodes", parent))

    now, then = parent_world(pose), parent_world(start)
    moved = pose.trs[root]["translation"]
    held = start.trs[root]["translation"]
    if parent is None:  # the world is the root's own frame: the same floats as ever
        kept = moved.copy()
        kept[0], kept[2] = held[0], held[2]
        pose.trs[root] = {**pose.trs[root], "translation": kept}
        return
    w_now = now[:3, :3] @ moved + now[:3, 3]
    w_then = then[:3, :3] @ held + then[:3, 3]
    target = np.array([w_then[0], w_now[1], w_then[2]])
    try:
        local = np.linalg.solve(now[:3, :3], target - now[:3, 3])
    except np.linalg.LinAlgError:
        warnings.append("animation.in_place: the root's parent is degenerate; motion is kept")
        return
    pose.trs[root] = {**pose.trs[root], "translation": local}


def _parents(g: Gltf) -> dict[int, int]:
    """Each node's parent (the first that names it as a child)."""
    parent: dict[int, int] = {}
    for p, n in enumerate(g.items("nodes")):
        kids = n.get("children", []) if isinstance(n, dict) else []
        for c in kids if isinstance(kids, list) else []:
            if isinstance(c, int):
                parent.setdefault(c, p)
    return parent
