# TensorBoard event files in the run directory; figures every `figure_every` iterations.
tensorboard: true
figure_every: 10
progress: true
