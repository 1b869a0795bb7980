"""Controller benchmarks: solve time of FAMPC and NMPC on one recorded problem sequence."""
