"""The critics that ship with stlkit, one folder per rule: R_I2/, R_I6/, R_G1/.

Each holds the final `critic.pt` of one training phase of `stlkit experiment` (weights in half
precision, no optimizer state), its `config.json` and its `metrics.csv`; `experiment.json` names
the experiment they come from and the windows it held out, which `stlkit demo` drives. They are
copied here by `stlkit experiment --out DIR --ship` and loaded with
`stlkit.learning.agent.load_critic_cost(folder)`, which reads them with `torch.load(weights_only=True)`.
"""
