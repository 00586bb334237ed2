# The paper's training set (Fig. 3): 9 starts x 9 surge forces (100..300 N) = 81 scenarios.
name: paper_train
