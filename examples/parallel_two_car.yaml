# A parallel flexible manipulator of the preset's topology (REFERENCE.md section 2: two
# cars on one rail driven by F1, F2, a long arm on car 1 carrying the end-effector and a
# short arm on car 2 closing the loop) with other proportions: a long arm of 0.90 m with
# the loop joint at 0.40 m (not its middle), a short arm of 0.50 m, other masses and a
# start at alpha = 55 deg. The rigid inverse kinematics of relocate.kinematics (Newton
# on the end-effector and loop equations) gives its trajectory; the closed forms with
# these lengths are its test oracle (tests/test_kinematics.py).
# Units SI, angles in rad.
name: parallel_two_car
material: {E: 2.1e11, rho: 7850.0, damping: 1.0e-3}
modes: 3
reduction: arm
bodies:
  - name: car_1
    joint: {kind: prismatic, parent: ground, at: [0.0, 0.0], axis: 0.0}
    parts: [{kind: rigid, start: 0.0, end: 0.0, mass: 2.5, inertia: 0.0}]
  - name: car_2
    joint: {kind: prismatic, parent: ground, at: [0.0, 0.0], axis: 0.0}
    parts: [{kind: rigid, start: 0.0, end: 0.0, mass: 1.8, inertia: 0.0}]
  - name: long_arm
    joint: {kind: revolute, parent: car_1, at: 0.0, actuated: false}
    modes: 3            # per elastic link: 6 shape functions for the arm
    parts:
      - {kind: rigid, start: 0.0, end: 0.050, mass: 0.25, inertia: 1.2e-4}
      - {kind: elastic, start: 0.050, end: 0.350, thickness: 0.002, height: 0.080, elements: 16}
      - {kind: rigid, start: 0.350, end: 0.450, mass: 0.50, inertia: 8.0e-4}
      - {kind: elastic, start: 0.450, end: 0.850, thickness: 0.002, height: 0.080, elements: 16}
      - {kind: rigid, start: 0.850, end: 0.900, mass: 0.40, inertia: 2.0e-4}
  - name: short_arm
    joint: {kind: revolute, parent: car_2, at: 0.0, actuated: false}
    modes: 3
    parts:
      - {kind: rigid, start: 0.0, end: 0.060, mass: 0.25, inertia: 1.5e-4}
      - {kind: elastic, start: 0.060, end: 0.440, thickness: 0.002, height: 0.080, elements: 16}
      - {kind: rigid, start: 0.440, end: 0.500, mass: 0.15, inertia: 1.0e-4}
end_effector: {body: long_arm, x: 0.900}
loops:
  - {name: short_arm-long_arm, body_a: short_arm, x_a: 0.500, body_b: long_arm, x_b: 0.400}
# from P0 = 0.9 [cos 55 deg, sin 55 deg] (s1 = 0) to P0 + (0.20, -0.15): 0.25 m, alpha
# from 55 to 40.7 deg, beta (90-180 deg branch) from 139.1 to 148.5 deg
trajectory: {start: [0.5162187927159415, 0.7372368398600926],
             end: [0.7162187927159416, 0.5872368398600926], t0: 0.2, tf: 1.2, horizon: 1.6}
