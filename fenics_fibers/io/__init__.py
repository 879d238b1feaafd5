"""Files: the gmsh network file, meshio import/export, result tables, fields and checkpoints."""
