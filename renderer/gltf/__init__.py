"""glTF 2.0 loading: container and accessors, nodes, the scene's primitives."""

from renderer.gltf.container import GLB_MAGIC, SUPPORTED_EXTENSIONS, Gltf, Resolver, parse_glb
from renderer.gltf.scene import (
    GltfOptions,
    from_glb,
    from_gltf,
    open_gltf,
    place,
    poses,
    resolve_clip,
)

__all__ = [
    "GLB_MAGIC",
    "SUPPORTED_EXTENSIONS",
    "Gltf",
    "GltfOptions",
    "Resolver",
    "from_glb",
    "from_gltf",
    "open_gltf",
    "parse_glb",
    "place",
    "poses",
    "resolve_clip",
]
