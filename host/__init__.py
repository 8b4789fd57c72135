"""Host side of dzsim: grids, face ids, camera, the driver, compositing, outputs, CLI, the Python API
(README.md, docs/)."""
import os

# numba's omp threading layer (GNU OpenMP) spins between parallel loops by default; on a machine
# whose cores other processes share, a spinning thread starves the one that has work and a 2-thread
# render ran 10x slower than 1 thread (the functional level: two short parallel loops per pass).
# Sleeping waits cost microseconds per loop.  A user's own OMP_WAIT_POLICY is kept.
os.environ.setdefault("OMP_WAIT_POLICY", "passive")
