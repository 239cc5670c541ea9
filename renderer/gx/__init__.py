"""The CPU reference of `spec/semantics.md` (numpy float64, vectorised over vertices).

This is the oracle: the GPU shaders and every test are held against it.
"""

from renderer.gx.evaluate import VertexResult, evaluate, evaluate_points

__all__ = ["VertexResult", "evaluate", "evaluate_points"]
