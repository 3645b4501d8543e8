"""Fabrication: flat strips for laser, vinyl or paper cutting, and torsion-free supports (Appendix C).

:func:`fabricate` turns a :class:`ctubes.Tube` (or a list of them, e.g. a network),
or a line-network tube (:class:`ctubes.variants.line_network.NetworkTube`, Fig. 20: one part per
graph edge, see :mod:`ctubes.fabrication.topology` for how shared gluing curves are
joined) into files a cutter takes as they are; :class:`FabricationOptions` holds every
setting as a flat, documented field (``FabricationOptions.FIELDS``).

Pipeline (each step a small module with pure functions):

1. ``unroll``: every strip unrolled quad by quad. Each quad is planar, so its four
   edges and both diagonals keep their lengths (to round-off).
2. ``chain``: across the seam of a closed tube whose end meets its start with
   cyclic shift ``k``, strip ``s`` continues as strip ``s + k``: the strips become
   ``gcd(k, N)`` continuous chains (one for the 240-degree trefoil of Fig. 1).
3. ``overlap``: pairs of quads that overlap once flat (reported, and cut apart
   unless ``split_overlaps`` is off).
4. ``segments``: cuts at quad boundaries so that segments fit the sheet, honour
   ``max_segment_length`` / ``segments``, and pack well.
5. ``tabs`` and ``labels``: glue tabs, zipper tabs (with slits in the partner) or
   stitching holes; segment ids, neighbour ids along glued edges, index ticks
   every ``tick_every`` quads; every label inside its part, clear of any cut.
6. ``nest``: parts placed on as few sheets as the sparrow heuristic finds
   (``sparrow``; raster masks, FFT correlation and bottom-left placement as
   the fallback), at least ``spacing + kerf`` apart, with a calibration square
   per sheet; each nesting is cached for the next run (``nestcache``).
7. Writers: ``strips.svg`` (mm, layers cut / score / engrave), ``strips.dxf``
   (ezdxf, units set, closed polylines, R2010 or R12), ``strips.pdf`` (one page
   per sheet at 1:1), ``strips.png``, ``strips_flat.obj`` (z = 0, strip groups and
   faces in the 3D order) and ``supports.obj`` (node axes, support patches, beams).

Examples
--------
>>> import tempfile, ctubes
>>> from ctubes.fabrication import FabricationOptions, fabricate
>>> X = ctubes.sample_spline(ctubes.sample_curve("trefoil", 18), 91, closed=True)
>>> tube = ctubes.build_tube(X, ctubes.regular_polygon(3, 0.3))
>>> res = fabricate(tube, FabricationOptions(tube_radius=15, joining="tabs", formats=("svg",)),
...                 tempfile.mkdtemp())
>>> res.strips, res.sheets >= 1, res.files["svg"].name
(3, True, 'strips.svg')
"""

from ctubes._lazy import lazy_attributes

__all__ = ["FabricationOptions", "FabricationResult", "fabricate", "plan", "resolve_scale"]

# Imported on first use (PEP 562): reading FabricationOptions (the design schema does) needs no JAX.
_LAZY = {"fabricate": "ctubes.fabrication.layout", "plan": "ctubes.fabrication.layout",
         "resolve_scale": "ctubes.fabrication.options", "FabricationOptions": "ctubes.fabrication.options",
         "FabricationResult": "ctubes.fabrication.result"}


__getattr__, __dir__ = lazy_attributes(globals(), _LAZY)
