"""Shared test setup."""

import os
import signal

os.environ.setdefault("RUST_LOG", "error")

# A suite started as a background job of a non-interactive shell (`cmd &` in a script, no job
# control) inherits SIGINT ignored, and an ignored signal stays ignored in every process the
# tests start: the Ctrl-C tests then watched a launch or a sweep shrug off their SIGINT and
# failed as if the code did (2026-12-22). Take SIGINT back, so children get Python's default.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
