"""Face ids (SPEC §2): face tables, the scene's one id table (mixed-scene ids), overset priority, seams, mesh checks,
and rays against faces."""
