"""Fabrication: flat strips for laser, vinyl or paper cutting, and torsion-free supports (Appendix C).

Start with :func:`fabricate` and :class:`FabricationOptions`.
"""

from .layout import fabricate
from .options import FabricationOptions
from .result import FabricationResult

__all__ = ["FabricationOptions", "FabricationResult", "fabricate"]
