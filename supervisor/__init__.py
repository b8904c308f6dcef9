"""RANT supervisor process."""
