# No TensorBoard, no progress bar (logging only).
tensorboard: false
figure_every: 0
progress: false
