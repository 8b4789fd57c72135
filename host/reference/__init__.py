"""The references the peel is checked against: the Garrity-style ray caster and the per-pixel sorted reference."""
