"""The rendering library: mesh loading, the GX reference, shader generation and GL drawing.

Imports neither FastAPI nor pydantic, and is importable without EGL (only `renderer.gl` touches
moderngl, and only when a context is asked for).
"""
