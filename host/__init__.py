"""Host side of dzsim: grids, face ids, camera, the driver, compositing, outputs, CLI."""
