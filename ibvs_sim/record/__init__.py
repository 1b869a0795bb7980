"""Rerun recordings of episodes: writing, the column layout, and reading them back."""
