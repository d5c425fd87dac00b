# A workspace of the serial preset for `relocate optimize serial --motions`: 20 random
# rest-to-rest lines, 1 s each (from t0 = 0.2 s, analysed to 1.6 s), between points
# drawn in the box below (m), and the worst of their f as the criterion.
random:
  count: 20
  box: [[0.12, -0.50], [0.36, -0.35]]
  duration: 1.0
  seed: 1
aggregate: worst
