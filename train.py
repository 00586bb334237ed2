"""``python train.py [hydra overrides]``: the same as ``safeguard-train``
(safeguard_nn.cli.train)."""

from safeguard_nn.cli.train import main

if __name__ == "__main__":
    main()
