"""Evaluation: trajectory errors (evo), later keypoints and detections."""
