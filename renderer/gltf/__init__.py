"""glTF 2.0 loading: container and accessors, nodes, the scene's primitives."""

from renderer.gltf.container import GLB_MAGIC, SUPPORTED_EXTENSIONS, Resolver, parse_glb
from renderer.gltf.scene import GltfOptions, from_glb, from_gltf

__all__ = [
    "GLB_MAGIC",
    "SUPPORTED_EXTENSIONS",
    "GltfOptions",
    "Resolver",
    "from_glb",
    "from_gltf",
    "parse_glb",
]
