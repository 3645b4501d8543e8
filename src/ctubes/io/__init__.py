"""Reading and writing files: meshes, polylines, atomic writes, Rhino .3dm and glTF .glb."""

from ctubes.io.atomic import atomic_write
from ctubes.io.gltf import write_glb
from ctubes.io.mesh import tube_mesh, write_obj, write_ply
from ctubes.io.nurbs import DirectrixNurbs, directrix_nurbs
from ctubes.io.rhino import write_3dm
from ctubes.io.scene import MeshPart, strip_meshes

__all__ = ["DirectrixNurbs", "MeshPart", "atomic_write", "directrix_nurbs", "strip_meshes", "tube_mesh",
           "write_3dm", "write_glb", "write_obj", "write_ply"]
