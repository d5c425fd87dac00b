# Nightly optimization runs: `relocate nightly --config examples/nightly.yaml --out reports/`
# (add --server http://127.0.0.1:8000 to run the jobs on a relocate server).
# A job regresses when its verdict changes, it fails after having succeeded, or its
# criterion value f is worse than in the previous report by more than `tolerance`
# (relative; a job may set its own).
tolerance: 0.05
jobs:
  - name: serial-gamma
    request:
      kind: optimize
      system: serial
      parameters: gamma
      bounds: {relative: 0.2}
      options: {particles: 12, iterations: 4, seed: 3}
  - name: serial-1.27-gamma
    request:
      kind: optimize
      system: serial-1.27
      options: {particles: 12, iterations: 4, seed: 3}
    tolerance: 0.10
  # the feedforward methods side by side (relocate compare serial --engine exudyn, the
  # table of docs/compare.md): the job failing is a regression (its rows are not compared)
  - name: serial-compare
    request:
      kind: compare
      system: serial
      options: {particles: 100, iterations: 50, seed: 1}
      compare: {engine: true}
