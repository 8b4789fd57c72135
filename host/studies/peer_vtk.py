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
Render() after camera.Modified().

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


def vtk_render(prepared, grid, repeat: int = 3) -> dict:
    """Render `prepared` (host.render.driver.Prepared, one grid) with VTK: {first_seconds, warm_seconds (the
    fastest of `repeat` warm renders), warm_seconds_all, tetrahedra, threads, image (H, W, 3) in [0, 1]}."""
    vtk = import_vtk()
    from vtk.util import numpy_support as ns
    ugrid = _vtk_grid(vtk, grid, prepared.scalar)
    mapper = vtk.vtkUnstructuredGridVolumeRayCastMapper()
    mapper.SetInputData(ugrid)
    mapper.AutoAdjustSampleDistancesOff()
    mapper.SetImageSampleDistance(1.0)
    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(_volume_property(vtk, prepared))
    ren = vtk.vtkRenderer()
    ren.SetBackground(0.0, 0.0, 0.0)
    ren.AddVolume(volume)
    camera = _camera(vtk, prepared.camera)
    ren.SetActiveCamera(camera)
    ren.ResetCameraClippingRange()
    rw = vtk.vtkRenderWindow()
    rw.SetOffScreenRendering(1)
    rw.SetMultiSamples(0)
    rw.SetSize(prepared.width, prepared.height)
    rw.AddRenderer(ren)
    t0 = time.perf_counter()
    rw.Render()
    first = time.perf_counter() - t0
    warm = []
    for _ in range(repeat):
        camera.Modified()
        t0 = time.perf_counter()
        rw.Render()
        warm.append(time.perf_counter() - t0)
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(rw)
    grab.SetInputBufferTypeToRGB()
    grab.ReadFrontBufferOff()
    grab.Update()
    img = ns.vtk_to_numpy(grab.GetOutput().GetPointData().GetScalars()).reshape(prepared.height, prepared.width, 3)
    rw.Finalize()
    return {"first_seconds": first, "warm_seconds": min(warm), "warm_seconds_all": warm,
            "tetrahedra": int(ugrid.GetNumberOfCells()), "threads": int(mapper.GetNumberOfThreads())
            if hasattr(mapper, "GetNumberOfThreads") else None,
            "vtk_version": vtk.vtkVersion.GetVTKVersion(), "image": img[::-1].astype(np.float64) / 255.0}
