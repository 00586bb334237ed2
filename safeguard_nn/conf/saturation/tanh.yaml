# sigma(B) = tanh(B / a), eq. (20).
kind: tanh
a: 3.0
