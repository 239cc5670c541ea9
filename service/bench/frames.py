"""`toonlit bench frames`: what a sprite sheet of directions x animation times costs in one
request against one request a frame, through the service's HTTP app in-process (routing,
validation, decoding, the GL worker, encoding: all but the socket), on a skinned, animated
figure built here (a tube of two joints, its upper half swinging while its root walks)."""

from __future__ import annotations

import base64
import json
import math
import statistics
import struct
from typing import Any

import numpy as np

# issue 24's goal: the 8 x 8 sheet at 128 px against the 64 single requests
GOAL_RATIO = 0.3
# and a request that names a stored model (mesh.model) spends at most this in decode
GOAL_STORED_DECODE_MS = 5.0
TEXTURE = 1024  # the textured walker's base colour, pixels a side


def _stored_decode_ms(client: Any, repeat: int) -> float:
    """The decode stage (Server-Timing) of requests naming a stored model: the textured,
    skinned figure at one animation time with the cel look (its base-colour texture read),
    stored once with POST /v1/models, then rendered by its id (the first render decodes and
    keeps the mesh and the texture; the ones measured after it do not)."""
    r = client.post(
        "/v1/models",
        content=walker_glb(texture=TEXTURE),
        headers={"Content-Type": "model/gltf-binary"},
    )
    assert r.status_code == 201, r.text
    ident = r.json()["id"]
    times = []
    for k in range(max(3, repeat) + 1):
        doc = {
            "mesh": {"model": ident},
            "image": {"width": 128 + k, "height": 128},
            "animation": {"time": 0.25},
            "look": {"kind": "cel"},
        }
        answer = client.post("/v1/render", json=doc)
        assert answer.status_code == 200, answer.text
        stages = dict(part.split(";dur=") for part in answer.headers["server-timing"].split(", "))
        if k:  # the first decodes into the store
            times.append(float(stages["decode"]))
    return statistics.median(times)


def walker_glb(rings: int = 24, segments: int = 32, texture: int = 0) -> bytes:
    """A GLB of a tube 2 units tall (rings x segments vertices), skinned to two joints at
    y = 0 and y = 1, with one second of animation: the upper joint swings 0 -> 70 -> 0 degrees
    about z while the root walks 1.2 units along +x. `texture` > 0 gives it a base-colour
    texture of that side (a PNG of stripes) on texture coordinates round the tube."""
    ys = np.linspace(0.0, 2.0, rings)
    angles = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    pos = np.array(
        [[0.2 * math.cos(a), y, 0.2 * math.sin(a)] for y in ys for a in angles], np.float32
    )
    nor = pos * np.array([1, 0, 1], np.float32)
    nor /= np.linalg.norm(nor, axis=1, keepdims=True)
    idx = []
    for r in range(rings - 1):
        for s in range(segments):
            a, b = r * segments + s, r * segments + (s + 1) % segments
            c, d = a + segments, b + segments
            idx += [a, c, b, b, c, d]
    joints = np.zeros((len(pos), 4), np.uint8)
    weights = np.zeros((len(pos), 4), np.float32)
    upper = np.clip((pos[:, 1] - 0.8) / 0.4, 0.0, 1.0)  # blended around the joint
    joints[:, 1] = 1
    weights[:, 0], weights[:, 1] = 1.0 - upper, upper
    ibm = np.stack([np.eye(4), np.eye(4)]).astype(np.float32)
    ibm[1, 3, 1] = -1.0  # column-major translate(0, -1, 0): [3][1] is column 3, row 1

    def quat(deg: float) -> list[float]:
        h = math.radians(deg) / 2
        return [0.0, 0.0, math.sin(h), math.cos(h)]

    times = np.array([0.0, 0.5, 1.0], np.float32)
    swing = np.array([quat(0), quat(70), quat(0)], np.float32)
    walk = np.array([[0, 0, 0], [0.6, 0.1, 0], [1.2, 0, 0]], np.float32)
    blob = bytearray()
    views: list[dict[str, Any]] = []
    accessors: list[dict[str, Any]] = []

    def add(arr: np.ndarray, kind: str, ctype: int, **extra: Any) -> int:
        while len(blob) % 4:
            blob.append(0)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": arr.nbytes})
        blob.extend(arr.tobytes())
        accessors.append(
            {"bufferView": len(views) - 1, "componentType": ctype, "count": len(arr), "type": kind}
            | extra
        )
        return len(accessors) - 1

    p = add(pos, "VEC3", 5126, min=pos.min(0).tolist(), max=pos.max(0).tolist())
    extra: dict[str, Any] = {}
    if texture:
        uv = np.array([[a / (2 * math.pi), y / 2.0] for y in ys for a in angles], np.float32)
        extra["TEXCOORD_0"] = add(uv, "VEC2", 5126)
    n = add(nor, "VEC3", 5126)
    i = add(np.array(idx, np.uint32), "SCALAR", 5125)
    j = add(joints, "VEC4", 5121)
    w = add(weights, "VEC4", 5126)
    m = add(ibm.reshape(2, 16), "MAT4", 5126)
    t = add(times, "SCALAR", 5126, min=[0.0], max=[1.0])
    sw = add(swing, "VEC4", 5126)
    wk = add(walk, "VEC3", 5126)
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"mesh": 0, "skin": 0},
            {"children": [2]},
            {"translation": [0.0, 1.0, 0.0]},
        ],
        "meshes": [
            {
                "primitives": [
                    {
                        "attributes": {
                            "POSITION": p,
                            "NORMAL": n,
                            "JOINTS_0": j,
                            "WEIGHTS_0": w,
                            **extra,
                        },
                        "indices": i,
                        **({"material": 0} if texture else {}),
                    }
                ]
            }
        ],
        "skins": [{"joints": [1, 2], "inverseBindMatrices": m}],
        "animations": [
            {
                "samplers": [{"input": t, "output": sw}, {"input": t, "output": wk}],
                "channels": [
                    {"sampler": 0, "target": {"node": 2, "path": "rotation"}},
                    {"sampler": 1, "target": {"node": 1, "path": "translation"}},
                ],
            }
        ],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    if texture:
        png = _stripes_png(texture)
        while len(blob) % 4:
            blob.append(0)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(png)})
        blob.extend(png)
        doc["images"] = [{"bufferView": len(views) - 1, "mimeType": "image/png"}]
        doc["textures"] = [{"source": 0}]
        doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
        doc["buffers"] = [{"byteLength": len(blob)}]
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    binary = bytes(blob) + b"\0" * (-len(blob) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text
    body += struct.pack("<II", len(binary), 0x004E4942) + binary
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def _stripes_png(side: int) -> bytes:
    """A side x side PNG of coloured stripes with some noise (so that it does not deflate to
    nothing), made the same way every time."""
    import io

    from PIL import Image

    rng = np.random.default_rng(7)
    y = np.arange(side)[:, None] * np.ones((1, side), np.int64)
    rgb = np.stack([y * 255 // side, (y // 32) % 2 * 160 + 60, np.full_like(y, 120)], axis=2)
    rgb = (rgb + rng.integers(0, 24, rgb.shape)).clip(0, 255).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(rgb, "RGB").save(buf, "PNG")
    return buf.getvalue()


def _shared_model(name: str) -> bytes | None:
    """A model of the shared test assets, where they are (TOONLIT_SHARED, or beside the
    checkout); None elsewhere: the benchmark then reports the shipped models alone."""
    import os
    from pathlib import Path

    roots = [os.environ.get("TOONLIT_SHARED", ""), str(Path(__file__).resolve().parents[3])]
    for root in roots:
        for where in (Path(root) / "assets" / name, Path(root) / "shared" / "assets" / name):
            if root and where.is_file():
                return where.read_bytes()
    return None


def _clip_seconds(glb: bytes) -> float:
    """The first clip's length, from its samplers' input accessors' max."""
    doc = json.loads(glb[20 : 20 + struct.unpack_from("<I", glb, 12)[0]])
    anim = doc["animations"][0]
    return max(float(doc["accessors"][smp["input"]]["max"][0]) for smp in anim["samplers"])


def run(repeat: int) -> dict[str, Any]:
    from fastapi.testclient import TestClient

    from service.bench.timing import machine, one_against_many
    from service.http.app import create_app
    from service.settings import Settings

    directions, times, side = 8, 8, 128

    def sheet_and_singles(
        glb: bytes, clip_s: float = 1.0, look: bool = False
    ) -> tuple[Any, list[Any]]:
        base: dict[str, Any] = {
            "mesh": {"glb": base64.b64encode(glb).decode()},
            "image": {"width": side, "height": side, "background": [0, 0, 0, 0]},
        }
        if look:  # the cel look draws the model in its own materials: its textures sampled
            base["look"] = {"kind": "cel"}
        views = [{"azimuth": 360.0 * k / directions, "elevation": 15.0} for k in range(directions)]
        sheet = {**base, "views": views, "animation": {"frames": times}}
        singles = [
            {**base, "views": [v], "animation": {"time": clip_s * k / times}}
            for v in views
            for k in range(times)
        ]
        return sheet, singles

    sheet, singles = sheet_and_singles(walker_glb())
    textured = sheet_and_singles(walker_glb(texture=TEXTURE), look=True)
    robot = _shared_model("RobotExpressive.glb")
    # no answer cache: every repeat renders (a cached repeat is a lookup, not a render)
    with TestClient(
        create_app(Settings(answer_cache_bytes=0)), base_url="http://localhost"
    ) as client:
        m_one, m_many = one_against_many(client.post, sheet, singles, repeat)
        t_one, t_many = one_against_many(client.post, *textured, repeat)
        rows = {"textured walker (1024 px base colour), cel look": (t_one, t_many)}
        if robot is not None:
            # its first clip (Dance) is about 1.8 s: the singles sample it as the sheet does
            r_sheet, r_singles = sheet_and_singles(robot, _clip_seconds(robot), look=True)
            rows["RobotExpressive.glb, cel look"] = one_against_many(
                client.post, r_sheet, r_singles, repeat
            )
        ready = client.get("/readyz").json()
        stored_ms = _stored_decode_ms(client, repeat)
    return {
        "stored_decode_median_ms": stored_ms,
        "goal_stored_decode_ms": GOAL_STORED_DECODE_MS,
        "benchmark": "frames",
        "directions": directions,
        "times": times,
        "image": f"{side}x{side}",
        "sheet_median_ms": m_one * 1e3,
        "singles_median_ms": m_many * 1e3,
        "ratio": m_one / m_many,
        "goal_ratio": GOAL_RATIO,
        "models": {
            name: {"sheet_median_ms": a * 1e3, "singles_median_ms": b * 1e3, "ratio": a / b}
            for name, (a, b) in rows.items()
        },
        "runs": repeat,
        "gl_renderer": ready.get("gl_renderer", "?"),
        "jit": ready.get("jit", "?"),
        **machine(),
    }


def format_report(r: dict[str, Any]) -> str:
    from service.bench.timing import where

    return "\n".join(
        [
            f"toonlit bench frames ({where(r)})",
            f"  a skinned, animated figure, {r['directions']} directions x {r['times']} times at "
            f"{r['image']}, PNG sheet, median of {r['runs']} interleaved runs",
            f"  one request (the sheet): {r['sheet_median_ms']:.1f} ms; "
            f"{r['directions'] * r['times']} single requests: {r['singles_median_ms']:.1f} ms "
            f"-> {r['ratio']:.3f}x (goal <= {r['goal_ratio']}x)",
            f"  a request naming a stored model (mesh.model; the textured walker at one time, cel look): decode {r['stored_decode_median_ms']:.2f} "
            f"ms (goal <= {r['goal_stored_decode_ms']:g} ms)",
            *(
                f"  {name}: the sheet {m['sheet_median_ms']:.1f} ms, {r['directions'] * r['times']} "
                f"singles {m['singles_median_ms']:.1f} ms -> {m['ratio']:.3f}x"
                for name, m in r.get("models", {}).items()
            ),
        ]
    )
