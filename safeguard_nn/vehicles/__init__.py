"""vehicles."""
