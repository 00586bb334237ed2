# @package _global_
# The unicycle's default: the paper's safeguard (Theorem 2 holds for any weights).
defaults:
  - paper
