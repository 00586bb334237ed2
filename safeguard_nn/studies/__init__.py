"""Studies over many runs: the paper's Figs. 5–6 comparison (bisection of a, ten a values),
tanh grids, currents and bends, the safety report, the paper's figures, the moving-obstacle
study (``moving``) and the Imazu benchmark runner (``imazu``).

Each study module is also a command line (``python -m safeguard_nn.studies.<name>``); nothing
is re-exported here, so a module name never hides a function of the same name.
"""
