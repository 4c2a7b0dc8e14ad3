"""Example detectors for the plugin tests (kept under tests/, not in the package)."""
