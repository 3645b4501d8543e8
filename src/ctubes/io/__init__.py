"""Reading and writing files: meshes, polylines, atomic writes."""

from ctubes.io.atomic import atomic_write
from ctubes.io.mesh import tube_mesh, write_obj, write_ply

__all__ = ["atomic_write", "tube_mesh", "write_obj", "write_ply"]
