# 20 held-out motions of the parallel preset for `relocate evaluate`: the box of
# examples/motions_parallel.yaml, another seed.
random:
  count: 20
  box: [[0.50, 0.75], [0.80, 0.95]]
  duration: 1.0
  seed: 1001
