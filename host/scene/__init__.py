"""Scene files (SPEC §1): the typed scene records, their parsing and every validator (the scene parser owns every
scene key)."""
