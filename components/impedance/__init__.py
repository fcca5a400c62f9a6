"""Cartesian impedance outer controller (DESIGN.md section 6, paper eq. 31)."""
