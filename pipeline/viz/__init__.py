"""Visualisation: Rerun recordings of episodes (recorded, converted or generated)."""
