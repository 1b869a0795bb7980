"""Shared test setup: importing ibvs_sim first selects the headless GL backend (EGL)."""

import ibvs_sim  # noqa: F401
