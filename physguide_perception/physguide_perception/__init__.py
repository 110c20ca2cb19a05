"""physguide_perception: keypoint formats and checks, detector, learned kinematic estimator."""
