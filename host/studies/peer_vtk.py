"""VTK as a speed peer (`dzsim bench --peer vtk`): the same scene rendered by VTK's unstructured-grid
volume ray caster, offscreen, in this process.

The grid is tetrahedralized (vtkDataSetTriangleFilter, before timing) and rendered by
vtkUnstructuredGridVolumeRayCastMapper on an EGL (Mesa llvmpipe) window at the scene's size, with
SPEC §4's camera: orthographic with parallel scale H s / 2 (s the world units per pixel) and view
up SPEC's `up`, or perspective with SPEC's eye and fov along the shorter side; pixel centres are
lined up by a half-pixel window-centre shift.  Optical model: a colour transfer function and the
opacity 1 - exp(-sigma u / D) per unit distance u sampled from the scene's transfer function at
256 points, shading off, linear interpolation (same extinction sigma / D per unit length as SPEC
§5's segments; VTK's integrator is not SPEC's segment model, so the images agree to tens of dB,
not bit for bit).  The first Render() builds the mapper's structures; the warm time is a later
Render() after camera.Modified().  `dzsim bench` alternates VTK's warm renders with dzsim's
renders (host.studies.bench) so that both see the same machine load.

Needs the optional extra `.[peers]` (the `vtk` wheel) and Mesa's EGL libraries (see README).
"""
from __future__ import annotations

import os
import time

import numpy as np

from host.errors import DzsimError

SAMPLES = 256


def import_vtk():
    """The vtk module with the EGL offscreen window, or a one-line error naming the extra."""
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    try:
        import vtk
    except ImportError:
        raise DzsimError("--peer vtk needs VTK: pip install 'dzsim[peers]' (the vtk wheel), and Mesa's EGL "
                         "libraries (apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1)") from None
    return vtk


def _vtk_grid(vtk, grid, scalar: np.ndarray):
    """A structured block or an unstructured mesh as a VTK data set with the node scalar."""
    from vtk.util import numpy_support as ns
    from host.faces.table import VTK_FACES
    from host.geometry.grid import StructuredGrid
    if isinstance(grid, StructuredGrid):
        if len(grid.blocks) != 1:
            raise DzsimError("--peer vtk: multi-block grids are not supported; use a one-block scene")
        b = grid.blocks[0]
        data = vtk.vtkStructuredGrid()
        data.SetDimensions(*b.dims)
        xyz = np.ascontiguousarray(b.xyz, np.float64)
    else:
        data = vtk.vtkUnstructuredGrid()
        xyz = np.ascontiguousarray(grid.points, np.float64)
        types = {"tetra": vtk.VTK_TETRA, "hexahedron": vtk.VTK_HEXAHEDRON, "wedge": vtk.VTK_WEDGE,
                 "pyramid": vtk.VTK_PYRAMID}
        for ctype, conn in grid.cells:
            if ctype not in VTK_FACES:
                raise DzsimError(f"--peer vtk: cell type {ctype} is not supported")
            for cell in np.asarray(conn, np.int64):
                data.InsertNextCell(types[ctype], len(cell), [int(c) for c in cell])
    points = vtk.vtkPoints()
    points.SetData(ns.numpy_to_vtk(xyz, deep=True))
    data.SetPoints(points)
    arr = ns.numpy_to_vtk(np.ascontiguousarray(scalar, np.float64), deep=True)
    arr.SetName("scalar")
    data.GetPointData().SetScalars(arr)
    tets = vtk.vtkDataSetTriangleFilter()
    tets.SetInputData(data)
    tets.Update()
    return tets.GetOutput()


def _volume_property(vtk, prepared):
    from host.scene.transfer import transfer
    lo, hi, points = prepared.transfer_lo, prepared.transfer_hi, prepared.transfer_points
    diagonal = 2.0 * prepared.camera.radius
    unit = diagonal / 100.0
    colour, opacity = vtk.vtkColorTransferFunction(), vtk.vtkPiecewiseFunction()
    for t in np.linspace(0.0, 1.0, SAMPLES):
        s = lo + t * (hi - lo)
        r, g, b, sigma = transfer(s, lo, hi, points)
        colour.AddRGBPoint(s, r, g, b)
        opacity.AddPoint(s, 1.0 - np.exp(-sigma * unit / diagonal))
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(colour)
    prop.SetScalarOpacity(opacity)
    prop.SetScalarOpacityUnitDistance(unit)
    prop.ShadeOff()
    prop.SetInterpolationTypeToLinear()
    return prop


def _camera(vtk, cam):
    c = vtk.vtkCamera()
    c.SetFocalPoint(*cam.centre)
    c.SetViewUp(*cam.up)
    if cam.projection == "orthographic":
        c.ParallelProjectionOn()
        c.SetPosition(*(cam.centre - 4.0 * cam.radius * cam.view))
        c.SetParallelScale(cam.height * cam.pixel_size / 2.0)
    else:
        c.SetPosition(*cam.eye)
        c.SetViewAngle(cam.fov)
        if cam.height > cam.width:
            c.SetUseHorizontalViewAngle(1)
    c.SetWindowCenter(-1.0 / cam.width, 1.0 / cam.height)
    return c


class VtkPeer:
    """One offscreen VTK renderer of `prepared` (host.render.driver.Prepared, one grid): `render()` times one
    Render() (the first builds the mapper's structures; later ones follow camera.Modified(), warm),
    `image()` reads the picture back (H, W, 3) in [0, 1], `close()` frees the window."""

    def __init__(self, prepared, grid):
        vtk = self.vtk = import_vtk()
        self.width, self.height = prepared.width, prepared.height
        self.ugrid = _vtk_grid(vtk, grid, prepared.scalar)
        self.mapper = mapper = vtk.vtkUnstructuredGridVolumeRayCastMapper()
        mapper.SetInputData(self.ugrid)
        mapper.AutoAdjustSampleDistancesOff()
        mapper.SetImageSampleDistance(1.0)
        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(_volume_property(vtk, prepared))
        ren = vtk.vtkRenderer()
        ren.SetBackground(0.0, 0.0, 0.0)
        ren.AddVolume(volume)
        self.camera = _camera(vtk, prepared.camera)
        ren.SetActiveCamera(self.camera)
        ren.ResetCameraClippingRange()
        self.window = rw = vtk.vtkRenderWindow()
        rw.SetOffScreenRendering(1)
        rw.SetMultiSamples(0)
        rw.SetSize(self.width, self.height)
        rw.AddRenderer(ren)
        self.renders = 0

    def render(self) -> float:
        """Seconds of wall time for one Render()."""
        if self.renders:
            self.camera.Modified()
        t0 = time.perf_counter()
        self.window.Render()
        self.renders += 1
        return time.perf_counter() - t0

    def image(self) -> np.ndarray:
        from vtk.util import numpy_support as ns
        grab = self.vtk.vtkWindowToImageFilter()
        grab.SetInput(self.window)
        grab.SetInputBufferTypeToRGB()
        grab.ReadFrontBufferOff()
        grab.Update()
        img = ns.vtk_to_numpy(grab.GetOutput().GetPointData().GetScalars()).reshape(self.height, self.width, 3)
        return img[::-1].astype(np.float64) / 255.0

    def facts(self) -> dict:
        m = self.mapper
        return {"tetrahedra": int(self.ugrid.GetNumberOfCells()),
                "threads": int(m.GetNumberOfThreads()) if hasattr(m, "GetNumberOfThreads") else None,
                "vtk_version": self.vtk.vtkVersion.GetVTKVersion()}

    def close(self) -> None:
        self.window.Finalize()
