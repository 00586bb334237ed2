"""``python -m safeguard_nn.export key=value ...``: the same as ``python -m
safeguard_nn.export.artifacts`` and ``safeguard-export`` (docs/export.md)."""

import sys

from safeguard_nn.export.artifacts import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
