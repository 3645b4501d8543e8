"""Reading and writing files: meshes, polylines, atomic writes, Rhino .3dm and glTF .glb.

The writers are imported on first use (PEP 562), so that modules needing only ``ctubes.io.atomic`` (the
``ctubes`` command's start, say) do not pay for scipy, trimesh or rhino3dm.
"""

from ctubes._lazy import lazy_attributes

__all__ = ["DirectrixNurbs", "MeshPart", "atomic_write", "directrix_nurbs", "strip_meshes", "tube_mesh",
           "write_3dm", "write_glb", "write_obj", "write_ply"]

_LAZY = {
    "atomic_write": "ctubes.io.atomic", "write_glb": "ctubes.io.gltf", "tube_mesh": "ctubes.io.mesh",
    "write_obj": "ctubes.io.mesh", "write_ply": "ctubes.io.mesh", "DirectrixNurbs": "ctubes.io.nurbs",
    "directrix_nurbs": "ctubes.io.nurbs", "write_3dm": "ctubes.io.rhino", "MeshPart": "ctubes.io.scene",
    "strip_meshes": "ctubes.io.scene",
}


__getattr__, __dir__ = lazy_attributes(globals(), _LAZY)
