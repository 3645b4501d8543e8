"""What :func:`ctubes.fabrication.fabricate` returns."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["FabricationResult"]


@dataclass
class FabricationResult:
    """Counts and files of one fabrication run.

    Attributes
    ----------
    strips : int
        Developable strips of the 3D tube.
    chains : int
        Continuous flat strips after seam chaining (e.g. 1 for the 240-degree trefoil).
    segments : int
        Parts cut from the chains (support patches included when requested).
    sheets : int
    material_use : tuple of float
        Part area over sheet area, per sheet.
    files : dict
        Output kind (``svg``, ``dxf``, ``pdf``, ``obj``, ``png``, ``supports``, ...) to path.
    scale : float
        Drawing units per model unit that was used.
    units : str
    shift : int or None
        Cyclic shift used for chaining (None: not chained).
    overlaps : list of dict
        Self-overlaps found in flat chains: ``chain``, ``kind`` (``overlap``: two quads apart overlap,
        cut apart when ``split``; ``fold``: quads folded over where the strip crosses its edge of
        regression, ``count`` of them, never fixed by cutting), ``quads`` (quad indices along the
        chain), ``at`` ((strip, j) of each) and ``split``.
    labels : int
        Labels placed.
    labels_skipped : int
        Labels that did not fit inside their part at ``min_label_height``.
    warnings : list of str
    sheet_parts : list of list of str
        Segment ids on each sheet.
    """

    strips: int = 0
    chains: int = 0
    segments: int = 0
    sheets: int = 0
    material_use: tuple = ()
    files: dict = field(default_factory=dict)
    scale: float = 1.0
    units: str = "mm"
    shift: int | None = None
    overlaps: list = field(default_factory=list)
    labels: int = 0
    labels_skipped: int = 0
    warnings: list = field(default_factory=list)
    sheet_parts: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-able summary."""
        out = dict(self.__dict__)
        out["material_use"] = list(self.material_use)
        out["files"] = {k: str(v) for k, v in self.files.items()}
        return out
