"""Learning the value of a traffic state from rule-robustness rewards.

`stlkit.learning.graph` turns states into a batched vehicle-to-vehicle graph, `stlkit.learning.critic` maps it
to V(s), `stlkit.learning.td` computes TD(λ) targets and fits the critic to them, and
`stlkit.learning.checkpoint` saves and restores a run. The submodules import torch; this package does
not, so that importing it (or `stlkit`) stays cheap.
"""
