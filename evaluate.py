"""``python evaluate.py [hydra overrides]``: the same as ``safeguard-evaluate``
(safeguard_nn.cli.evaluate)."""

from safeguard_nn.cli.evaluate import main

if __name__ == "__main__":
    main()
