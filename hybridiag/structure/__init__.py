"""Structural analysis of the truck model (thesis 4.1.1, 4.5, chapter 5)."""
