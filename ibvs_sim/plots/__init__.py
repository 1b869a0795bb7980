"""Figures from trajectories: one episode, a comparison, workspace maps and scene
snapshots (matplotlib)."""
