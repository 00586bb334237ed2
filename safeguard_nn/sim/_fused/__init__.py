"""_fused."""
