"""The scene document (pydantic) and the boundary to the renderer's frozen scene."""
