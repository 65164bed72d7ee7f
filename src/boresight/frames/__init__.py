"""Frames to stars: reading images, background, detection, photocentres, defects, simulation."""
