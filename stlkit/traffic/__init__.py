"""The traffic world: roads and vehicles, their file formats, the generator, the traffic
predicates and signals, and the monitor that checks recordings against the rules.

Built on `stlkit.lang`; knows nothing of the planner or of learning.
"""
