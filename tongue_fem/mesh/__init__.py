"""Meshes: nodes, cells per type, named sets, boundary faces, meshio I/O, plane slicing."""
from .mesh import CELL_TYPES, HEX8_FACES, NODES_PER_CELL, TET4_FACES, Mesh, MeshError

__all__ = ["CELL_TYPES", "HEX8_FACES", "NODES_PER_CELL", "TET4_FACES", "Mesh", "MeshError"]
