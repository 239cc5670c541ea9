"""glTF 2.0 loading: container and accessors, nodes, the scene's primitives."""

from renderer.gltf.container import GLB_MAGIC, SUPPORTED_EXTENSIONS, Resolver, parse_glb
from renderer.gltf.scene import from_glb, from_gltf

__all__ = ["GLB_MAGIC", "SUPPORTED_EXTENSIONS", "Resolver", "from_glb", "from_gltf", "parse_glb"]
