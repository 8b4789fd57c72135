"""Rendering: camera, the driver (prepare, the pass loop), the compositors, stats records and outputs."""
