"""Analytic antipodal grasps for a parallel-jaw gripper at a transferred keypoint."""
