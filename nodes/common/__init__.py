"""Helpers shared by several node families (no nodes here)."""
