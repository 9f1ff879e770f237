"""Indoor simulator: procedural S3DIS-like office floors, a batched level-camera renderer, the robot's
discrete moves with collision checks and noisy odometry, a vectorised exploration environment, and the
paper's map score against the ground-truth free grid."""
