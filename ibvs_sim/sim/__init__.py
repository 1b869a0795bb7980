"""Simulation layer: MJCF scene assembly, offscreen RGB-D rendering, velocity servo."""
