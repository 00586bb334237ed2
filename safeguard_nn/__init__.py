"""safeguard_nn: learned LOS guidance with a barrier-function safety guarantee.

Implements Foseid et al., "Learning Optimal Guidance Schemes with Safety Guarantees for
Underactuated Marine Vehicles" (equation numbers in docstrings refer to that paper).
"""

__version__ = "0.1.0"
