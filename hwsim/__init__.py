"""The Double Z Item Buffer unit: setup, span generator, Z unit, memory, pipeline, stats.

The host talks to it only through `hwsim.unit` (load faces, start pass, read back).  The unit
sees screen-space triangles with ids and depths, never grids or cells.
"""
