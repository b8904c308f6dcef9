"""Starting, watching and stopping a mission's processes, and assembling its results.

Sits above the process packages (world, agent, supervisor). See docs/architecture.md.
"""
