"""What a request's frames report: frames.json (the grid, each frame's cell, direction, time,
camera and bounds) and the box each frame framed."""

from __future__ import annotations

from typing import Any

from renderer.scene import Scene as RenderScene


def bounds_of(scene: RenderScene) -> dict[str, list[float]]:
    """The box the frame's camera framed (the model's bounds, or with shared framing their
    union over every frame), as answers report it."""
    lo, hi = scene.framed if scene.framed is not None else scene.mesh.bounds()
    return {"min": [float(x) for x in lo], "max": [float(x) for x in hi]}


def frames_meta(scenes: list[RenderScene], grid: dict[str, int]) -> dict[str, Any]:
    """frames.json: the sheet's grid, and each frame's cell, view and projection."""
    per_frame = [
        {
            "index": i,
            "column": i % grid["columns"],
            "row": i // grid["columns"],
            "direction": s.direction,
            "time": s.time,
            "view": s.camera.view.tolist(),
            "projection": s.camera.projection.tolist(),
            "bounds": bounds_of(s),
        }
        for i, s in enumerate(scenes)
    ]
    return {"grid": grid, "bounds": bounds_of(scenes[0]), "frames": per_frame}


# a frame's time on screen where the request names no spacing (one time, or views alone)
DEFAULT_FRAME_MS = 100


def _rows(scenes: list[RenderScene]) -> dict[int, list[int]]:
    """Each direction's frame indices, in frame order (a sheet's rows), by direction."""
    rows: dict[int, list[int]] = {}
    for i, s in enumerate(scenes):
        rows.setdefault(s.direction, []).append(i)
    return dict(sorted(rows.items()))


# an APNG frame's delay is a 16-bit numerator over 1000 (Pillow writes milliseconds): 65.535 s
MAX_FRAME_MS = 65_535


def durations_ms(scenes: list[RenderScene]) -> list[int]:
    """Each frame's time on screen in milliseconds: 1000 / sheet.fps when given; else the gap
    to its direction's next sampled time (the last one's: the gap before it, which for
    `frames: N` closes the loop), else 100 ms (one time, or views alone). At most
    MAX_FRAME_MS, which every answer (APNG, sheet.json) can carry."""
    layout = scenes[0].sheet if scenes else None
    if layout is not None and layout.fps is not None:
        return [min(max(1, round(1000.0 / layout.fps)), MAX_FRAME_MS)] * len(scenes)
    out = [DEFAULT_FRAME_MS] * len(scenes)
    for members in _rows(scenes).values():
        times = [scenes[i].time for i in members]
        if len(times) < 2 or any(t is None for t in times):
            continue
        ts = [float(t) for t in times if t is not None]
        for j, i in enumerate(members):
            gap = ts[j + 1] - ts[j] if j + 1 < len(ts) else ts[j] - ts[j - 1]
            if gap > 0:
                out[i] = min(max(1, round(gap * 1000)), MAX_FRAME_MS)
    return out


def sheet_json(
    scenes: list[RenderScene],
    grid: dict[str, int],
    image: str = "sprite_sheet.png",
) -> dict[str, Any]:
    """sheet.json in the Aseprite / TexturePacker JSON-array layout (service.frames.formats)."""
    from service.frames.formats import aseprite, describe

    return aseprite.write(describe(scenes, grid, image))


def direction_runs(
    scenes: list[RenderScene], durations: list[int] | None = None
) -> list[tuple[int, int, list[int]]]:
    """Each direction's frames: first and last index and their durations (ms; computed when
    not given)."""
    durations = durations_ms(scenes) if durations is None else durations
    return [
        (members[0], members[-1], [durations[i] for i in members])
        for members in _rows(scenes).values()
    ]
