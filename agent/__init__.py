"""RANT agent process."""
