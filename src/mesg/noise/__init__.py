"""Noise sources, their propagation through the loop, Allan deviation and the gyro's
figures of merit."""
