"""behaviors: the mission layer — loader, node registry, behaviour nodes, runner and the CLI.

May import `plugins` and `hal`; nothing below imports it.
"""
