"""Cartesian impedance outer controller (docs/design.md section 6, paper eq. 31)."""
