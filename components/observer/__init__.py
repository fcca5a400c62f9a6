"""EKF force observer and environment estimator (DESIGN.md section 7, paper eq. 36)."""
