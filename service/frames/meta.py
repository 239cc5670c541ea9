"""What a request's frames report: frames.json (the grid, each frame's cell, direction, time,
camera and bounds) and the box each frame framed."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from renderer.scene import Scene as RenderScene

if TYPE_CHECKING:
    from service.frames.sheet import Grid


def bounds_of(scene: RenderScene) -> dict[str, list[float]]:
    """The box the frame's camera framed (the model's bounds, or with shared framing their
    union over every frame), as answers report it."""
    lo, hi = scene.framed if scene.framed is not None else scene.mesh.bounds()
    return {"min": [float(x) for x in lo], "max": [float(x) for x in hi]}


def frames_meta(scenes: list[RenderScene], grid: Grid) -> dict[str, Any]:
    """frames.json: the sheet's grid, and each frame's cell (with its page and clip where the
    sheet has several), view and projection."""
    clips = len({s.clip_index for s in scenes}) > 1
    per_frame = []
    for i, s in enumerate(scenes):
        page, column, row = grid.places.cells[i]
        frame: dict[str, Any] = {"index": i, "column": column, "row": row}
        if grid.pages > 1:
            frame["page"] = page + 1
        frame |= {"direction": s.direction, "time": s.time}
        if clips:
            frame["clip"] = s.clip
        frame |= {
            "view": s.camera.view.tolist(),
            "projection": s.camera.projection.tolist(),
            "bounds": bounds_of(s),
        }
        per_frame.append(frame)
    return {"grid": grid.meta(), "bounds": bounds_of(scenes[0]), "frames": per_frame}


# a frame's time on screen where the request names no spacing (one time, or views alone)
DEFAULT_FRAME_MS = 100


def _rows(scenes: list[RenderScene]) -> dict[tuple[int, int], list[int]]:
    """Each run's frame indices, in frame order (a sheet's rows), by clip (of
    animation.clips) and direction."""
    rows: dict[tuple[int, int], list[int]] = {}
    for i, s in enumerate(scenes):
        rows.setdefault((s.clip_index, s.direction), []).append(i)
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


def sheet_json(scenes: list[RenderScene], grid: Grid) -> dict[str, Any]:
    """sheet.json in the Aseprite / TexturePacker JSON-array layout (service.frames.formats):
    the first page's."""
    from service.frames.formats import aseprite, describe

    return aseprite.write(describe(scenes, grid).page(0))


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
