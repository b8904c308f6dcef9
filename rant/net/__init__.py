"""Transport and the clock's plumbing: Zenoh sessions, topology, radio loss, lifecycle.

Imports only :mod:`rant.core`. See docs/architecture.md.
"""
