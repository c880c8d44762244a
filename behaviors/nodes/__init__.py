"""botlab's behaviour nodes: composites and decorators (on py_trees), and leaves that call plugins."""
