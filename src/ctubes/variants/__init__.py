"""Variants of the construction: smooth C-tubes, cone-nets, rigid folding, line networks."""

__all__ = []
