"""Small utilities shared by every layer: packaged data, TOML reading, progress bars and
signals. Import only :mod:`ibvs_sim.core`."""
