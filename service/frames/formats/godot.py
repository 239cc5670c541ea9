"""sheet.tres (Godot 4) and sheet.godot3.tres (Godot 3): a SpriteFrames resource with one animation
a tag, each frame an AtlasTexture region of the sheet image (with its margin when trimmed, so
that every frame keeps its source size) and the clip's speed.

Godot has no per-frame pivot: an AnimatedSprite2D (Godot 4) or AnimatedSprite (Godot 3), centred
by default, puts the pivot on the node's position with its `offset` set to the resource's
metadata "offset" (`metadata/offset` in Godot 4, `__meta__` in Godot 3; read it with
`frames.get_meta("offset")`): (w * (0.5 - pivot_x), h * (0.5 - pivot_y)) of the source size. Godot 4 frames also carry their duration relative to the animation's speed; Godot 3 plays
one speed a clip (its first frame's)."""

from __future__ import annotations

import math

from service.frames.formats import Sheet, Tag


def _speed(sheet: Sheet, tag: Tag) -> tuple[float, list[float]]:
    """Frames a second and each frame's duration in those frames (Godot 4's relative time)."""
    ms = [sheet.cells[i].duration_ms for i in range(tag.first, tag.last + 1)]
    base = ms[0]
    return 1000.0 / base, [m / base for m in ms]


def _num(x: float) -> str:
    return f"{x:.6g}" if not math.isclose(x, round(x)) else f"{round(x)}.0"


def offset(sheet: Sheet) -> tuple[float, float]:
    w, h = sheet.source
    return w * (0.5 - sheet.pivot[0]), h * (0.5 - sheet.pivot[1])


def write(sheet: Sheet, version: int = 4) -> str:
    cells = sorted({i for t in sheet.tags for i in range(t.first, t.last + 1)})
    src_w, src_h = sheet.source
    ox, oy = offset(sheet)

    def region(i: int) -> tuple[str, str]:
        c = sheet.cells[i]
        rect = f"Rect2({c.x}, {c.y}, {c.w}, {c.h})"
        margin = f"Rect2({sheet.trim[0]}, {sheet.trim[1]}, {src_w - c.w}, {src_h - c.h})"
        return rect, margin

    lines: list[str] = []
    steps = len(cells) + 2
    if version == 4:
        lines += [f'[gd_resource type="SpriteFrames" load_steps={steps} format=3]', ""]
        lines += [f'[ext_resource type="Texture2D" path="res://{sheet.image}" id="1"]', ""]
    else:
        lines += [f'[gd_resource type="SpriteFrames" load_steps={steps} format=2]', ""]
        lines += [f'[ext_resource path="res://{sheet.image}" type="Texture" id=1]', ""]
    for i in cells:
        rect, margin = region(i)
        if version == 4:
            lines += [f'[sub_resource type="AtlasTexture" id="AtlasTexture_{i}"]']
            lines += ['atlas = ExtResource("1")']
        else:
            lines += [f'[sub_resource type="AtlasTexture" id={i + 1}]']
            lines += ["atlas = ExtResource( 1 )"]
        lines += [f"region = {rect}"]
        if sheet.trimmed:
            lines += [f"margin = {margin}"]
        lines += [""]
    lines += ["[resource]"]
    animations = []
    for tag in sheet.tags:
        fps, durations = _speed(sheet, tag)
        indices = range(tag.first, tag.last + 1)
        if version == 4:
            frames = ", ".join(
                f'{{\n"duration": {_num(d)},\n"texture": SubResource("AtlasTexture_{i}")\n}}'
                for i, d in zip(indices, durations, strict=True)
            )
            animations.append(
                f'{{\n"frames": [{frames}],\n"loop": true,\n"name": &"{tag.name}",\n'
                f'"speed": {_num(fps)}\n}}'
            )
        else:
            frames = ", ".join(f"SubResource( {i + 1} )" for i in indices)
            animations.append(
                f'{{\n"frames": [ {frames} ],\n"loop": true,\n"name": "{tag.name}",\n'
                f'"speed": {_num(fps)}\n}}'
            )
    if version == 4:
        lines += [f"animations = [{', '.join(animations)}]"]
        lines += [f"metadata/offset = Vector2({_num(ox)}, {_num(oy)})"]
    else:
        lines += [f"animations = [ {', '.join(animations)} ]"]
        lines += [f'__meta__ = {{\n"offset": Vector2( {_num(ox)}, {_num(oy)} )\n}}']
    return "\n".join(lines) + "\n"
