"""The command-line edges: Hydra entry points (``safeguard-train``, ``safeguard-evaluate``,
``train.py``, ``evaluate.py``), the other console scripts, and how errors become one
``ERROR:`` line and an exit status (:mod:`safeguard_nn.cli.run`). The only layer that receives
a Hydra ``DictConfig``; it turns it into typed objects (:func:`safeguard_nn.config.to_typed`).
"""
