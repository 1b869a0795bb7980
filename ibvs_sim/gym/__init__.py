"""The gymnasium environment and its registration (registration imports no MuJoCo)."""
