"""Runs the free-flyer's controllers against plants (MuJoCo physics and the ideal model)."""
