"""Reference trajectory: square wave with trapezoidal-velocity transitions (docs/design.md section 8)."""
