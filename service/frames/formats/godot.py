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

from service.frames.formats import Page, Sheet, Tag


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
    """The resource of every page: an ext_resource a page image (and a map), an AtlasTexture
    a frame. A normal map goes where each Godot reads it: Godot 4 draws an AtlasTexture of a
    CanvasTexture (its diffuse_texture the page, normal_texture the page's normal sheet);
    Godot 3 takes animation `<tag>_normal` as `<tag>`'s normal map (SpriteFrames' rule)."""
    v4 = version == 4
    pages = sheet.pages or (Page(sheet.image, sheet.size),)
    src_w, src_h = sheet.source
    ox, oy = offset(sheet)
    normals = [dict(p.maps).get("normal") for p in pages]
    lines: list[str] = []
    ext: dict[str, str] = {}  # image -> its ext_resource reference

    def ext_resource(image: str) -> str:
        if image not in ext:
            n = len(ext) + 1
            if v4:
                lines.append(f'[ext_resource type="Texture2D" path="res://{image}" id="{n}"]')
                ext[image] = f'ExtResource("{n}")'
            else:
                lines.append(f'[ext_resource path="res://{image}" type="Texture" id={n}]')
                ext[image] = f"ExtResource( {n} )"
        return ext[image]

    for page, normal in zip(pages, normals, strict=True):
        ext_resource(page.image)
        if normal is not None:
            ext_resource(normal)
    lines.append("")
    atlas = {p.image: ext[p.image] for p in pages}
    subs: list[str] = []
    if v4:  # a page with a normal map is drawn through a CanvasTexture
        for k, (page, normal) in enumerate(zip(pages, normals, strict=True)):
            if normal is None:
                continue
            subs += [f'[sub_resource type="CanvasTexture" id="CanvasTexture_{k}"]']
            subs += [f"diffuse_texture = {ext[page.image]}", f"normal_texture = {ext[normal]}", ""]
            atlas[page.image] = f'SubResource("CanvasTexture_{k}")'
    cells = sorted({i for t in sheet.tags for i in range(t.first, t.last + 1)})
    ids: dict[tuple[int, bool], str] = {}

    def atlas_texture(i: int, normal: bool) -> str:
        c = sheet.cells[i]
        page = pages[c.page]
        source = ext[normals[c.page] or ""] if normal else atlas[page.image]
        n = len(ids) + 1
        ref = f'SubResource("AtlasTexture_{n}")' if v4 else f"SubResource( {n} )"
        subs.append(
            f'[sub_resource type="AtlasTexture" id="AtlasTexture_{n}"]'
            if v4
            else f'[sub_resource type="AtlasTexture" id={n}]'
        )
        subs.append(f"atlas = {source}")
        subs.append(f"region = Rect2({c.x}, {c.y}, {c.w}, {c.h})")
        if sheet.trimmed:
            subs.append(
                f"margin = Rect2({sheet.trim[0]}, {sheet.trim[1]}, {src_w - c.w}, {src_h - c.h})"
            )
        subs.append("")
        ids[(i, normal)] = ref
        return ref

    for i in cells:
        atlas_texture(i, False)
    if not v4:
        for i in cells:
            if normals[sheet.cells[i].page] is not None:
                atlas_texture(i, True)
    steps = len(ext) + _subs(subs) + 1  # every resource the file loads, and itself
    head = f'[gd_resource type="SpriteFrames" load_steps={steps} format={3 if v4 else 2}]'
    animations = []
    for tag in sheet.tags:
        fps, durations = _speed(sheet, tag)
        indices = list(range(tag.first, tag.last + 1))
        refs = [ids[(i, False)] for i in indices]
        animations.append(_animation(v4, tag.name, fps, refs, durations))
        if not v4 and all((i, True) in ids for i in indices):
            refs = [ids[(i, True)] for i in indices]
            animations.append(_animation(v4, f"{tag.name}_normal", fps, refs, durations))
    out = [head, "", *lines, *subs, "[resource]"]
    if v4:
        out += [f"animations = [{', '.join(animations)}]"]
        out += [f"metadata/offset = Vector2({_num(ox)}, {_num(oy)})"]
    else:
        out += [f"animations = [ {', '.join(animations)} ]"]
        out += [f'__meta__ = {{\n"offset": Vector2( {_num(ox)}, {_num(oy)} )\n}}']
    return "\n".join(out) + "\n"


def _subs(subs: list[str]) -> int:
    return sum(1 for line in subs if line.startswith("[sub_resource"))


def _animation(v4: bool, name: str, fps: float, refs: list[str], durations: list[float]) -> str:
    if v4:
        frames = ", ".join(
            f'{{\n"duration": {_num(d)},\n"texture": {ref}\n}}'
            for ref, d in zip(refs, durations, strict=True)
        )
        return (
            f'{{\n"frames": [{frames}],\n"loop": true,\n"name": &"{name}",\n'
            f'"speed": {_num(fps)}\n}}'
        )
    return (
        f'{{\n"frames": [ {", ".join(refs)} ],\n"loop": true,\n"name": "{name}",\n'
        f'"speed": {_num(fps)}\n}}'
    )
