"""The geometry core: curves, splines, generatrices, Algorithm 1, M-tubes, metrics, tubes."""

__all__ = []
