# Evaluation set of Fig. 6: the 9 training starts at 2.2 m/s steady surge speed.
name: paper_eval
speed_mps: 2.2
