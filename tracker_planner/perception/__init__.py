"""Perception core: colour detection, landmark EKF localizer, target tracker, calibration."""
