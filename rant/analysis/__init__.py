"""What a finished run means: evaluation, metrics, run data, statistics, figures, recording.

Reads run folders; sits above :mod:`rant.launch`. See docs/architecture.md.
"""
