"""Shared test helpers: synthetic data builders, oracles, the pty servo emulator, paths.

Test modules import from here, never from one another (tests/repo/test_test_layout.py).
"""
