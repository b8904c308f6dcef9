"""Credentials, access control and TLS for a mission (``python -m rant.security generate``)."""

from rant.security.generate import generate, main, roles

__all__ = ["generate", "main", "roles"]
