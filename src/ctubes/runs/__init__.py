"""The run pipeline: optimize a design's stages, write every output, the report."""

__all__ = []
