"""Monte Carlo sweeps on Dask: spec files, episode rows, the result table and its summary."""
