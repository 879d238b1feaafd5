"""Pictures: matplotlib curves of a run or a study, pyvista renderings of a network."""
