"""Test doubles of the process cores, shipped as library code for tests and benchmarks."""
