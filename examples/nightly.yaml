# Nightly optimization runs: `relocate nightly --config examples/nightly.yaml --out reports/`
# (add --server http://127.0.0.1:8000 to run the jobs on a relocate server).
# A job regresses when its verdict changes, it fails after having succeeded, or its
# criterion value f is worse than in the previous report by more than `tolerance`
# (relative; a job may set its own). Each entry records its result's model (kinematics,
# reduction, shape functions, version): a job whose model changed is reported as a change
# of model, and its numbers are not compared.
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
  # one output for the workspace (docs/workspace.md): the swarm over 20 random motions
  # (examples/motions_serial.yaml) and the feedforward of its optimum along a new motion
  - name: serial-workspace-gamma
    request:
      kind: optimize
      system: serial
      motions: {random: {count: 20, box: [[0.12, -0.50], [0.36, -0.35]], duration: 1.0, seed: 1}}
      options: {particles: 30, iterations: 12, seed: 1}
  - name: serial-workspace-feedforward
    request:
      kind: feedforward
      system: serial
      output: {gamma: [[3.119939339, 4.115896421, 1.647638014, 0, 0, 0], [2.763020163, 26.28570861, 20.56762217, 9.362992472, 5.404059959, 5.326536381]]}
      trajectory: {kind: line, start: [0.20, -0.40], end: [0.32, -0.50]}
      rate: 1000
  # the feedforward methods side by side (relocate compare serial --engine exudyn, the
  # table of docs/compare.md): the job failing is a regression (its rows are not compared)
  - name: serial-compare
    request:
      kind: compare
      system: serial
      options: {particles: 100, iterations: 50, seed: 1}
      compare: {engine: true}
  # the parallel machine's OCP on the 5 ms grid, started from the 20 ms grid's optimum
  # (docs/compare.md), beside rigid computed torque (P1) and the exact output (P4)
  - name: parallel-compare-ocp
    request:
      kind: compare
      system: parallel
      compare: {methods: [rigid, exact, ocp], engine: true}
  # the example machines' tables of docs/compare.md (their swarms as there)
  - name: two-link-compare
    system_file: two_link.yaml
    request:
      kind: compare
      options: {particles: 30, iterations: 12, seed: 1}
      compare: {engine: true}
  - name: parallel-two-car-compare
    system_file: parallel_two_car.yaml
    request:
      kind: compare
      options: {particles: 12, iterations: 4, seed: 0}
      compare: {engine: true}
  # your own machines (docs/machines.md): each example's swarm of 30 x 10 and its
  # verification in the independent engine
  - name: single-link-gamma
    system_file: single_link.yaml
    request: {kind: optimize, options: {particles: 30, iterations: 10, seed: 1}}
  - name: vertical-two-link-gamma
    system_file: vertical_two_link.yaml
    request: {kind: optimize, options: {particles: 30, iterations: 10, seed: 1}}
  - name: three-link-pose-gamma
    system_file: three_link_pose.yaml
    request: {kind: optimize, options: {particles: 30, iterations: 10, seed: 1}}
  - name: pick-and-place-gamma
    system_file: pick_and_place.yaml
    request: {kind: optimize, options: {particles: 30, iterations: 10, seed: 1}}
  - name: two-link-arc-gamma
    system_file: two_link_arc.yaml
    request: {kind: optimize, options: {particles: 30, iterations: 10, seed: 1}}
  - name: two-link-samples-gamma
    system_file: two_link_samples.yaml
    request: {kind: optimize, options: {particles: 30, iterations: 10, seed: 1}}
  - name: vertical-two-link-rigid-verify
    system_file: vertical_two_link.yaml
    request: {kind: invert, output: rigid, method: classical}
    verify: true
  # the swarms' outputs of docs/machines.md (30 x 10, seed 1) replayed in the engine
  - name: single-link-swarm-verify
    system_file: single_link.yaml
    request: {kind: invert, method: classical, output: {gamma: [[9.759948956173673, 9.37701403168217]]}}
    verify: true
  - name: vertical-two-link-swarm-verify
    system_file: vertical_two_link.yaml
    request: {kind: invert, method: classical, output: {gamma: [[3.8699971374997353, 2.89686734037765, 0.8942261794430121, 0.0, 0.0, 0.0], [3.2466738635598817, 46.76497366915195, 24.885181363849497, 12.77959574244861, 8.55302125679943, 10.18050701692083]]}}
    verify: true
  - name: three-link-pose-swarm-verify
    system_file: three_link_pose.yaml
    request: {kind: invert, method: classical, output: {gamma: [[26.565650088125402, 39.464119745926865, 0.0, 0.0], [16.715763342378853, 91.14690915420495, 56.45655443127129, 76.26384428321167], [0.0, 0.0, 26.662612162966763, 201.2172936748294]]}}
    verify: true
  - name: pick-and-place-swarm-verify
    system_file: pick_and_place.yaml
    request: {kind: invert, method: classical, output: {gamma: [[26.824273252393926, 35.57340390907528, 0.0, 0.0], [15.809476211812571, 112.27710652502182, 47.80974507142736, 68.87844979516245]]}}
    verify: true
  - name: two-link-arc-swarm-verify
    system_file: two_link_arc.yaml
    request: {kind: invert, method: classical, output: {gamma: [[26.128779609405065, 38.12424835379681, 0.0, 0.0], [16.729873509011163, 121.74168379209222, 49.01117356138687, 60.44881837339075]]}}
    verify: true
  - name: two-link-samples-swarm-verify
    system_file: two_link_samples.yaml
    request: {kind: invert, method: classical, output: {gamma: [[25.846582464864312, 42.56129677036125, 0.0, 0.0], [16.039791463647845, 124.78426948959324, 48.63971823444716, 61.99094374263659]]}}
    verify: true
  # the five-bar's weights swarm of docs/machines.md (30 x 10, seed 1, the compiled loop
  # engine) and its optimum's feedforward (servo-constraints) replayed in the engine
  - name: five-bar-weights
    system_file: five_bar.yaml
    request: {kind: optimize, parameters: weights, options: {particles: 30, iterations: 10, seed: 1}}
  - name: five-bar-swarm-verify
    system_file: five_bar.yaml
    request: {kind: invert, method: classical, approach: servo, output: {weights: [0.7900146204354046, 0.49478193472604204, 0.9735988415369495, 0.912384632965304]}}
    verify: true
  # the long reproductions at full size (relocate cases --check: S3's and P2's 100 x 50
  # swarms, the S2* search on serial-paper, the engine's replays of S3, P1 and P4, P1-P4
  # on the linear kinematics) against the references in relocate/cases/reference/; the
  # suite pins them at reduced size
  - name: cases-check
    check: [all]
