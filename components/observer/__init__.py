"""EKF force observer and environment estimator (docs/design.md section 7, paper eq. 36)."""
