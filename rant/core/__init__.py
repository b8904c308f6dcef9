"""The contract every process shares: config and defaults, wire messages, keys, seeding.

Lowest layer: imports nothing else of RANT. See docs/architecture.md.
"""
