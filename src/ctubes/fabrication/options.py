"""Options of the fabrication pipeline: one flat dataclass of plain values.

Every field carries a ``doc`` string (and its unit) in :func:`dataclasses.field`
metadata, so that the design-file documentation can be generated from
:data:`FabricationOptions.FIELDS`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ctubes.errors import InvalidInputError
from ctubes.fabrication.cad import check_cad_formats

__all__ = ["DEFAULT_FORMATS", "FabricationOptions", "FORMATS", "MM_PER_UNIT", "resolve_scale"]

MM_PER_UNIT = {"mm": 1.0, "in": 25.4}


def _f(default, doc: str, unit: str = "", choices: tuple = ()):
    return field(default=default, metadata={"doc": doc, "unit": unit, "choices": choices})


#: Every file kind ``fabrication.formats`` can ask for.
FORMATS = ("svg", "dxf", "pdf", "obj", "png", "supports", "assembly", "3dm", "glb")
#: What is written when ``fabrication.formats`` is not given: all but the 3D files (``3dm`` needs the
#: optional rhino3dm package).
DEFAULT_FORMATS = ("svg", "dxf", "pdf", "obj", "png", "supports", "assembly")


@dataclass(frozen=True)
class FabricationOptions:
    """How to turn a tube into cutting files. Lengths are in ``units`` unless stated otherwise.

    The defaults suit millimetres and a 600 x 400 mm laser bed.

    Examples
    --------
    >>> opts = FabricationOptions(sheet_width=300, sheet_height=200)
    >>> opts.sheet_width, opts.units
    (300, 'mm')
    >>> "kerf" in FabricationOptions.FIELDS
    True
    >>> FabricationOptions.from_dict({"margin": 5}).margin
    5
    """

    units: str = _f("mm", "drawing unit of every length option and of the SVG, DXF and PDF files", "",
                    ("mm", "in"))
    scale: float = _f(0.0, "drawing units per model unit; 0 derives it from target_length or tube_radius "
                      "(or uses 1 when both are 0)", "units per model unit")
    target_length: float = _f(0.0, "length of the directrix once built, used when scale is 0", "units")
    tube_radius: float = _f(0.0, "mean circumradius of the cross-sections once built, used when scale and "
                            "target_length are 0", "units")
    sheet_width: float = _f(600.0, "sheet (laser bed) width", "units")
    sheet_height: float = _f(400.0, "sheet (laser bed) height", "units")
    margin: float = _f(10.0, "free border between the sheet edge and any part", "units")
    spacing: float = _f(4.0, "smallest gap between two parts, on top of the kerf", "units")
    kerf: float = _f(0.15, "width of material the cutter removes; parts are kept this much further apart",
                     "units")
    kerf_compensation: bool = _f(False, "offset cut outlines outward by kerf / 2 so parts come out at size")
    outline_offset: float = _f(0.0, "extra outward offset of every outline, e.g. for material thickness "
                               "(negative shrinks)", "units")
    rotation: str = _f("free", "part rotations allowed when packing: any angle, or only 0/180 degrees with "
                       "the strip running along the sheet's x axis (material grain)", "", ("free", "grain"))
    nesting: str = _f("auto", "how parts are nested on the sheets: auto (the sparrow heuristic of spyrrow where it "
                      "saves a sheet over the raster packer), sparrow, or raster (bottom-left raster masks only); "
                      "without spyrrow installed every choice uses the raster packer", "",
                      ("auto", "sparrow", "raster"))
    nest_time: float = _f(20.0, "time limit of the sparrow nesting, all sheets together", "seconds")
    nest_seed: int = _f(0, "random seed of the sparrow nesting: the same seed gives the same sheets")
    print_page: str = _f("A4", "paper of strips.pdf: each sheet is tiled onto pages of this size at 1:1 (with "
                         "overlap marks, page numbers and a check square), after an overview page; 'sheet' prints "
                         "one page per sheet at the sheet's size", "", ("A4", "Letter", "sheet"))
    max_segment_length: float = _f(0.0, "longest segment along the strip; 0 = only limited by the sheet",
                                   "units")
    segments: int = _f(0, "target number of strip segments in all, shared among the chains by length and cut "
                       "at equal lengths (more where a segment would not fit the sheet); 0 = as few as fit", "parts")
    segment_rows: int = _f(0, "0: choose the segment size that needs the fewest sheets (1 to 4 rows of parts per "
                           "sheet), or 1 when max_segment_length or segments is set; k >= 1: segments fit a band "
                           "1/k of the sheet high", "rows")
    chain_seams: bool = _f(True, "follow strips across the seam of a closed tube (cyclic shift) and join them "
                           "into one continuous strip")
    closure_tolerance: float = _f(1e-3, "largest closure error (relative to the cross-section's diagonal) at "
                                  "which the ends of a closed tube count as matching for chaining")
    split_overlaps: bool = _f(True, "cut a strip where it would overlap itself once flat (otherwise only "
                              "report it)")
    labels: bool = _f(True, "engrave segment ids, neighbour ids along glued edges and index ticks")
    label_height: float = _f(4.0, "largest text height", "units")
    min_label_height: float = _f(1.0, "smallest text height; a label that does not fit at this size is "
                                 "left out and counted", "units")
    tick_every: int = _f(5, "index tick every this many quads along glued edges; 0 = no ticks", "quads")
    tick_length: float = _f(2.0, "length of an index tick, inward from the edge", "units")
    fold_lines: bool = _f(True, "score the rulings between quads: mountain folds dash-dotted and valley folds "
                          "dashed, as seen on the drawn side, alike in every sheet file (SVG and DXF layers "
                          "SCORE_MOUNTAIN and SCORE_VALLEY, the PDF and PNG with a legend, Rhino layers "
                          "flat::score::mountain and ::valley)")
    min_fold_angle: float = _f(1.0, "folds bent less than this are left unscored; score lines closer than two "
                               "kerfs to a stronger one are dropped so they do not burn through", "degrees")
    label_side: str = _f("inside", "which face of the parts is drawn (labels, ticks, scores): the tube's inside, "
                         "so no marks show (parts are mirrored as needed), or its outside", "",
                         ("inside", "outside"))
    side_mark: bool = _f(True, "engrave a 'this side in' (or 'out') mark on every part")
    text_outlines: bool = _f(False, "write text as engraved outlines instead of font text, for cutters without "
                             "fonts")
    joining: str = _f("none", "how glued edges are joined: plain edges, glue tabs on one side, interlocking "
                      "zipper tabs (alternating, barbed heads through slits in the partner, Fig. 1) or stitching "
                      "holes on both sides", "", ("none", "tabs", "zipper", "holes"))
    tab_width: float = _f(6.0, "height of a glue or zipper tab out from its edge", "units")
    tab_angle: float = _f(45.0, "angle of a glue tab's slanted ends to the edge", "degrees")
    tab_quads: int = _f(4, "quads covered by one tab", "quads")
    tab_side: str = _f("alternate", "which part of a glued edge carries the tabs: alternating along the edge, "
                       "or always the same one", "", ("alternate", "one_sided"))
    end_joint: str = _f("tab", "how two segments of one strip are joined where the strip was cut: a plain butt "
                        "joint, a glue tab on the end of the first segment that goes under the next, or a "
                        "splice plate (its own part, the strip across the cut) glued behind both", "",
                        ("none", "tab", "splice"))
    splice_length: float = _f(12.0, "how far a splice plate reaches into each of the two segments it joins",
                              "units")
    thickness: float = _f(0.0, "material thickness: zipper slits are cut this wide (0 = a single line, for paper)",
                          "units")
    hole_diameter: float = _f(1.0, "diameter of stitching holes", "units")
    hole_spacing: float = _f(8.0, "distance between stitching holes along an edge", "units")
    hole_inset: float = _f(2.0, "distance of stitching holes from the edge", "units")
    calibration_square: float = _f(10.0, "side of the calibration square on every sheet; 0 = none", "units")
    supports: bool = _f(False, "also lay out the support patches (directrix to gluing curves, Appendix C) "
                        "as flat parts")
    beam_width: float = _f(3.0, "width of the support beams in supports.obj", "units")
    beam_height: float = _f(6.0, "height of the support beams in supports.obj", "units")
    per_sheet_files: bool = _f(True, "with more than one sheet, also write strips_sheet<k>.svg and .dxf, one "
                               "file per sheet without sheet borders, ready for the cutter")
    dxf_version: str = _f("R2010", "DXF version: R2010 (LWPOLYLINE) or the older R12 (POLYLINE)", "",
                          ("R2010", "R12"))
    cut_color: str = _f("#ff0000", "stroke colour of the cut layer (SVG; DXF uses the nearest ACI colour)")
    inner_cut_color: str = _f("#ff00ff", "stroke colour of the inner cut layer (slits, holes: cut before the "
                              "outlines)")
    score_color: str = _f("#0000ff", "stroke colour of the score (fold line) layer")
    engrave_color: str = _f("#000000", "stroke colour of the engrave (labels) layer")
    stroke_width: float = _f(0.01, "hairline stroke width in the SVG", "mm")
    png_dpi: float = _f(60.0, "resolution of strips.png", "dots per inch of the drawing")
    formats: tuple = _f(DEFAULT_FORMATS,
                        "files to write: svg, dxf, pdf, obj (strips_flat.obj), png, supports (supports.obj), "
                        "assembly (assembly.png: the tube with every part's id where it goes), and on request "
                        "3dm (tube.3dm for Rhino, mm: NURBS directrix, strip meshes, supports, flat parts; needs "
                        "`pip install 'ctubes[rhino]'`) and glb (tube.glb, glTF 2.0: strips, directrix, supports)")

    FIELDS = None  # set below: {name: {"default", "doc", "unit", "choices", "type"}}

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise :class:`InvalidInputError` naming the first bad field."""
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            choices = f.metadata.get("choices")
            if choices and value not in choices:
                raise InvalidInputError(f"fabrication.{f.name}: expected one of {list(choices)}, received {value!r}")
        positive = ["sheet_width", "sheet_height", "label_height", "min_label_height", "tab_quads",
                    "hole_diameter", "hole_spacing", "beam_width", "beam_height", "png_dpi", "stroke_width",
                    "nest_time"]
        nonneg = ["scale", "target_length", "tube_radius", "margin", "spacing", "kerf", "max_segment_length",
                  "closure_tolerance", "tick_every", "segment_rows", "segments", "tick_length", "tab_width",
                  "hole_inset", "calibration_square", "nest_seed", "splice_length", "thickness", "min_fold_angle"]
        for name in positive:
            if not getattr(self, name) > 0:
                raise InvalidInputError(f"fabrication.{name}: expected a positive number, received "
                                        f"{getattr(self, name)!r}")
        for name in nonneg:
            if not getattr(self, name) >= 0:
                raise InvalidInputError(f"fabrication.{name}: expected a number >= 0, received "
                                        f"{getattr(self, name)!r}")
        if not 5.0 <= self.tab_angle <= 90.0:
            raise InvalidInputError(f"fabrication.tab_angle: expected degrees in [5, 90], received {self.tab_angle!r}")
        if 2 * self.margin >= min(self.sheet_width, self.sheet_height):
            raise InvalidInputError(f"fabrication.margin: {self.margin!r} leaves no room on a "
                                    f"{self.sheet_width} x {self.sheet_height} sheet")
        unknown = set(self.formats) - set(FORMATS)
        if unknown:
            raise InvalidInputError(f"fabrication.formats: unknown format(s) {sorted(unknown)}; expected a subset "
                                    f"of {', '.join(FORMATS)}")
        check_cad_formats(self.formats)

    @property
    def mm_per_unit(self) -> float:
        return MM_PER_UNIT[self.units]

    @classmethod
    def from_dict(cls, data: dict) -> FabricationOptions:
        """Build from a plain mapping (e.g. a design file's ``[fabrication]`` table); lists become tuples."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise InvalidInputError(f"fabrication: unknown option(s) {sorted(unknown)}; expected some of "
                                    f"{sorted(names)}")
        clean = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        return cls(**clean)

    def to_dict(self) -> dict:
        """Plain mapping of every field (tuples as lists)."""
        return {f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
                for f in dataclasses.fields(self)}


FabricationOptions.FIELDS = {
    f.name: {"default": f.default, "type": type(f.default).__name__, "doc": f.metadata["doc"],
             "unit": f.metadata["unit"], "choices": f.metadata["choices"]}
    for f in dataclasses.fields(FabricationOptions)
}


def resolve_scale(tube, options: FabricationOptions) -> float:
    """Drawing units per model unit from ``scale``, ``target_length`` or ``tube_radius`` (first non-zero)."""
    if options.scale > 0:
        return float(options.scale)
    if options.target_length > 0:
        L = float(np.linalg.norm(np.diff(tube.directrix, axis=0), axis=1).sum())
        return options.target_length / L
    if options.tube_radius > 0:
        r = float(np.linalg.norm(tube.vertices - tube.directrix[:, None, :], axis=-1).mean())
        return options.tube_radius / r
    return 1.0
