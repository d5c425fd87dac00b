# The parallel flexible manipulator of REFERENCE.md section 2 (the `parallel` preset),
# with one change: the end-effector part (rigid C) twice as heavy, 0.60 kg and
# J_c = 3.0e-4 kg m^2 instead of the chosen 0.30 kg and 1.5e-4 kg m^2. It shows how the
# factor between cases P1 and P2 depends on that mass (README, "Parallel manipulator").
# Units SI, angles in rad. Run:  relocate cases examples/parallel_heavy_tip.yaml
name: parallel_heavy_tip
material: {E: 2.1e11, rho: 7850.0, damping: 1.0e-3}
modes: 3
reduction: arm
bodies:
  - name: car_1
    joint: {kind: prismatic, parent: ground, at: [0.0, 0.0], axis: 0.0}
    parts: [{kind: rigid, start: 0.0, end: 0.0, mass: 2.0, inertia: 0.0}]
  - name: car_2
    joint: {kind: prismatic, parent: ground, at: [0.0, 0.0], axis: 0.0}
    parts: [{kind: rigid, start: 0.0, end: 0.0, mass: 2.0, inertia: 0.0}]
  - name: long_arm
    joint: {kind: revolute, parent: car_1, at: 0.0, actuated: false}
    modes: 3            # per elastic link: 6 shape functions for the arm
    parts:
      - {kind: rigid, start: 0.0, end: 0.060, mass: 0.30, inertia: 1.5e-4}
      - {kind: elastic, start: 0.060, end: 0.460, thickness: 0.002, height: 0.080, elements: 16}
      - {kind: rigid, start: 0.460, end: 0.621, mass: 0.60, inertia: 1.5e-3}
      - {kind: elastic, start: 0.621, end: 1.021, thickness: 0.002, height: 0.080, elements: 16}
      - {kind: rigid, start: 1.021, end: 1.081, mass: 0.60, inertia: 3.0e-4}
  - name: short_arm
    joint: {kind: revolute, parent: car_2, at: 0.0, actuated: false}
    modes: 3
    parts:
      - {kind: rigid, start: 0.0, end: 0.080, mass: 0.30, inertia: 2.0e-4}
      - {kind: elastic, start: 0.080, end: 0.480, thickness: 0.002, height: 0.080, elements: 16}
      - {kind: rigid, start: 0.480, end: 0.560, mass: 0.20, inertia: 1.5e-4}
end_effector: {body: long_arm, x: 1.081}
loops:
  - {name: short_arm-long_arm, body_a: short_arm, x_a: 0.560, body_b: long_arm, x_b: 0.5405}
# from the initial end-effector point P0 = 1.081 [cos 60 deg, sin 60 deg] to P0 + (0.20, -0.15)
trajectory: {start: [0.5405, 0.9361734614909781], end: [0.7405, 0.7861734614909781],
             t0: 0.2, tf: 1.2, horizon: 1.6}
