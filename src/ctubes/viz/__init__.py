"""Pictures: PNG renders without OpenGL, standalone 3D snapshots, the strip palette."""

__all__ = []
