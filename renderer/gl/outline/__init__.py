"""The outline pass, one module a method (hull, screen; the silhouette ring is a finish on
the final image, silhouette.py), their ink in one place (ink.py): an ink line drawn into the final image's own pass, after the lit surface
and before the multisample resolve. Two methods (schemas.scene.Outline says when each is better):

* hull: back faces pushed out along their normals in clip space and drawn in the ink colour
  behind the lit surface, the console technique; with a crease angle, the mesh's crease and
  material-boundary edges are drawn as quads of the line's width.
* screen: the mesh drawn once more into a surface buffer (eye-space position, material id,
  face normal); a full-screen pass marks the pixels on the near side of every depth
  discontinuity and, with a crease angle, those whose neighbour is across a crease or another
  material; a second full-screen pass inks every pixel within the width of a mark."""

from __future__ import annotations

from typing import Any

from renderer.gl.outline import hull, lines, screen
from renderer.gl.outline.edges import _crease_edges, crease_edges, material_ids
from renderer.gl.outline.hull import HullMethod
from renderer.gl.outline.lines import LinesMethod
from renderer.gl.outline.screen import ScreenMethod
from renderer.scene import Scene

SHADERS = {**hull.SHADERS, **screen.SHADERS, **lines.SHADERS}


class OutlinePass(HullMethod, LinesMethod, ScreenMethod):
    _outline_progs: dict[str, Any]

    def _outline_prog(self, name: str) -> Any:
        prog = self._outline_progs.get(name)
        if prog is None:
            vs, fs = SHADERS[name]
            prog = self._outline_progs[name] = self.ctx.program(
                vertex_shader=vs, fragment_shader=fs
            )
        return prog

    def _outline(self, scene: Scene, ibo: Any, owned: list[Any], vao_for: Any) -> None:
        """The scene's outline, drawn into the bound (final image's) framebuffer."""
        outline = scene.outline
        assert outline is not None
        if outline.method == "screen":
            self._screen(scene, ibo, owned)
            return
        if outline.method == "lines":
            self._lines(scene, ibo, owned)
            return
        self._hull(scene, ibo, vao_for, owned)
        if outline.crease_angle is not None:
            self._creases(scene, owned)


__all__ = ["OutlinePass", "_crease_edges", "crease_edges", "material_ids"]
