"""The user-facing entries: the ``rant`` command and ``launch.py``'s command line."""
