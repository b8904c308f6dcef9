"""RANT world process."""
