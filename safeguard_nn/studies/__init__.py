"""Studies over many runs: the paper's Figs. 5–6 comparison (bisection of a, ten a values),
tanh grids, currents and bends, the safety report, and the paper's figures.

Each study module is also a command line (``python -m safeguard_nn.studies.<name>``); nothing
is re-exported here, so a module name never hides a function of the same name.
"""
