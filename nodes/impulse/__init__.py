"""Impulse design: the animator's force impulses (wind, head moves, forces on strands)."""
