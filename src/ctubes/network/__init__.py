"""Tube networks with rigid connectors (section 5, Fig. 21)."""
