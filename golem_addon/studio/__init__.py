"""Synthetic stereo studio: renders stereo takes with exact ground truth. Pure (numpy/OpenCV)."""
