"""Host side of dzsim, in layers (each imports only those below it; tests/test_layering.py):

  errors, threads   the user-error type, numba's core count
  scene/            scene records, parsing and every validator
  geometry/         grids, PLOT3D and VTK readers, synthetic grids, fields, surface and primitive meshes
  faces/            face tables, the scene's one id table, overset priority, seams, mesh checks, ray-face kernels
  reference/        the reference ray caster and the per-pixel sorted reference
  render/           camera, the driver (prepare, run_peel), compositors, stats records, outputs
  studies/          sweep, report, ordering, stability, bench, the additional-uses report
  cli, rtl_cmd      the `dzsim` command line
  api               the Python API (docs/api.md)

User documentation: README.md and docs/.
"""
import os

# numba's omp threading layer (GNU OpenMP) spins between parallel loops by default; on a machine
# whose cores other processes share, a spinning thread starves the one that has work and a 2-thread
# render ran 10x slower than 1 thread (the functional level: two short parallel loops per pass).
# Sleeping waits cost microseconds per loop.  A user's own OMP_WAIT_POLICY is kept.
os.environ.setdefault("OMP_WAIT_POLICY", "passive")
