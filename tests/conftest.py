"""Shared test setup."""

import os

os.environ.setdefault("RUST_LOG", "error")
