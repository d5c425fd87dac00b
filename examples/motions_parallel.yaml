# A workspace of the parallel preset for `relocate optimize parallel --parameters weights
# --motions`: 8 random rest-to-rest lines, 1 s each (t0 = 0.2 s, analysed to 1.6 s),
# between points drawn in the box below (m), the worst of their f as the criterion.
random:
  count: 8
  box: [[0.50, 0.75], [0.80, 0.95]]
  duration: 1.0
  seed: 1
aggregate: worst
