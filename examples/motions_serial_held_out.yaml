# 20 held-out motions of the serial preset for `relocate evaluate`: the same box as
# examples/motions_serial.yaml, another seed.
random:
  count: 20
  box: [[0.12, -0.50], [0.36, -0.35]]
  duration: 1.0
  seed: 1001
