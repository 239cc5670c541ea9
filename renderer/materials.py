"""glTF material inputs of a loaded mesh: material colours in a pair's vertex colour, each
material slot's texture coordinates, and the batches of consecutive primitives of one material
(their textures, culling and alpha mode). What the scene asks for arrives resolved and checked
(schemas/materials.py); here it meets the mesh."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from renderer import budget
from renderer import mesh as meshes
from renderer.errors import SceneError
from renderer.images import decode_image
from renderer.scene import Batch, Texture


def material_colors(mesh: meshes.Mesh, gltf_pairs: frozenset[int]) -> meshes.Mesh:
    """material_source "gltf": the pairs' vertex colour input becomes the primitives' glTF
    material colours, and the channel reads it as a vertex colour, so the shader, the CPU
    reference and the dump all see one per-vertex value."""
    if not gltf_pairs:
        return mesh
    n = mesh.vertex_count
    white = np.full((n, 4), 255, np.uint8)
    # no glTF materials (a builtin, arrays): glTF's default material, white, times the colours
    matcol = mesh.material_colors
    if matcol is None:
        matcol = mesh.colors0 if mesh.colors0 is not None else white
    original1 = mesh.colors1 if mesh.colors1 is not None else mesh.colors0
    colors0 = matcol if 0 in gltf_pairs else mesh.colors0
    # pair 1 falls back to COLOR_0 (semantics.md section 2): keep what it read before
    colors1 = matcol if 1 in gltf_pairs else original1
    return replace(mesh, colors0=colors0, colors1=colors1)


def slot_uvs(mesh: meshes.Mesh, uv_slots: Mapping[str, str]) -> meshes.Mesh:
    """A texgen reading uv0 / uv1 for a material texture reads, instead, each primitive's own
    coordinates for that slot's texture (TEXCOORD_n and KHR_texture_transform, from the
    loader). `uv_slots`: the coordinate set -> the slot it serves."""
    changes: dict[str, Any] = {}
    for src, slot in uv_slots.items():
        uv = dict(mesh.material_uv).get(slot)
        changes[src] = uv if uv is not None else np.zeros((mesh.vertex_count, 2))
    return replace(mesh, **changes) if changes else mesh


def make_batches(
    mesh: meshes.Mesh,
    textures: tuple[Texture, ...],
    slots: Mapping[int, str],
    cull: Literal["none", "back", "front", "material"],
    shades_nearest: bool,
    max_size: int,
    warnings: list[str],
) -> tuple[Batch, ...]:
    """Consecutive primitives of one material become one batch with that material's textures
    in the scene's material `slots` (texture index -> slot), its culling (cull "material") and
    its alpha mode. `shades_nearest`: the reference tier at the pixel rate, which draws BLEND
    opaque. Nothing to batch (no glTF primitives, or nothing that differs by material): ()."""
    if not mesh.primitives:
        return ()
    materials = mesh.materials

    def material(i: int | None) -> meshes.Material:
        return materials[i] if i is not None else meshes.DEFAULT_MATERIAL

    used = {p.material for p in mesh.primitives}
    alpha = any(material(i).alpha_mode != "OPAQUE" for i in used)
    if not slots and cull != "material" and not alpha:
        return ()
    if alpha and shades_nearest:
        warnings.append(
            "reference accuracy at the pixel rate shades the nearest surface only: BLEND "
            "materials are drawn opaque, and MASK pixels below the cutoff show the background"
        )
    decoded: dict[tuple[int, str, str, int, bool], Texture] = {}
    kept: list[object] = []  # the arrays whose ids key `decoded`, alive while it is
    # one OPAQUE copy of an image (its alpha set to 255) however many samplers and slots use
    # it, and every image's GL upload, charged once: a Texture per (image, filters, wraps,
    # slot, opaque) shares its texels (a copy each took 2.9 GB for one 1 MiB image)
    opaque_of: dict[int, NDArray[np.uint8]] = {}
    charged: set[int] = set()
    spent = budget.current()

    def upload(texels: NDArray[np.uint8], loc: tuple[str | int, ...]) -> None:
        if id(texels) not in charged:
            charged.add(id(texels))
            spent.charge(texels.nbytes, loc, "the texture's upload")

    def slot_texture(t: int, mat: meshes.Material) -> Texture:
        ref = mat.texture(slots[t])
        if ref is None:
            return textures[t]  # white
        tex = textures[t]
        loc = ("textures", t, "material")
        if ref.image >= len(mesh.images) or not mesh.images[ref.image]:
            raise SceneError(loc, f"the model's image {ref.image} is not embedded")
        # decoded once per source within the request (renderer.images), and one Texture per
        # decoded source: the GL upload goes by Texture, so 16 image entries of one 4096x4096
        # source are one 64 MiB upload, not 16
        texels = decode_image(mesh.images[ref.image], loc, max_size)
        kept.append(texels)
        opaque = mat.alpha_mode == "OPAQUE"
        ident = (id(texels), ref.filter, f"{ref.wrap},{ref.wrap_t},{ref.min_filter}", t, opaque)
        if ident not in decoded:
            if opaque and texels.shape[2] == 4:
                source = texels
                if id(source) not in opaque_of:
                    opaque_of[id(source)] = source
                    if not (source[..., 3] == 255).all():
                        # glTF 2.0 section 3.9.4: an OPAQUE material ignores its texture's alpha
                        spent.charge(source.nbytes, loc, "the OPAQUE material's texture")
                        copy = source.copy()
                        copy[..., 3] = 255
                        copy.flags.writeable = False
                        opaque_of[id(source)] = copy
                        kept.append(copy)
                texels = opaque_of[id(source)]
            texels = np.ascontiguousarray(texels)
            upload(texels, loc)
            decoded[ident] = Texture(
                texels,
                ref.filter or tex.filter,
                ref.wrap,
                tex.texel_rule,
                ref.wrap_t,
                ref.min_filter,
            )
        return decoded[ident]

    batches: list[Batch] = []
    groups: list[list[meshes.Primitive]] = []
    for prim in mesh.primitives:
        if groups and groups[-1][-1].material == prim.material:
            groups[-1].append(prim)
        else:
            groups.append([prim])
    for group in groups:
        mat = material(group[0].material)
        first, last = group[0], group[-1]
        own = tuple(slot_texture(t, mat) if t in slots else tex for t, tex in enumerate(textures))
        batches.append(
            Batch(
                first_triangle=first.first_triangle,
                triangle_count=last.first_triangle + last.triangle_count - first.first_triangle,
                first_vertex=first.first_vertex,
                vertex_count=last.first_vertex + last.vertex_count - first.first_vertex,
                textures=own,
                cull=("none" if mat.double_sided else "back") if cull == "material" else cull,
                alpha=mat.alpha_mode.lower(),  # type: ignore[arg-type]
                cutoff=mat.alpha_cutoff,
            )
        )
    return tuple(batches)
