# Evaluation set of Fig. 5: the 9 training starts at 3.5 m/s steady surge speed.
name: paper_eval
speed_mps: 3.5
