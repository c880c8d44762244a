"""plugins: the robot-agnostic algorithms (control, mapping, localization, planning, vision).

Pure: arrays and `hal.messages` in, results out. Plugins import nothing else of botlab.
"""
