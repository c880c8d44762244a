"""plugins: the robot-agnostic algorithms (control, mapping, localization, planning, vision).

Pure: arrays and `hal.messages` in, results out. Plugins import nothing else of botlab.

`protocols.py`: the roles a mission fills with a plugin of its choice (the planner, the frontier
finder, the tag detector), as `typing.Protocol`s.
"""
