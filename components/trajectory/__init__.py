"""Reference trajectory: square wave with trapezoidal-velocity transitions (DESIGN.md section 8)."""
