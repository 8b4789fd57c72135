"""Geometry: grid data, PLOT3D and VTK readers, synthetic grids, node fields, polygon surfaces and primitive meshes."""
