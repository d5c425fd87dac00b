# The two-link example arm in the vertical plane: the same machine as two_link.yaml with
# gravity along -y (relocate.systems.schema). The inverse model starts from the static
# equilibrium under gravity with the beams deflected, and its zero dynamics are
# linearized about that deflected state. Hanging, the upper arm is in tension, which
# stiffens it: the quadratic deformation kinematics carry that geometric stiffening (the
# linear ones deflect 14 % more than the independent engine under the arm's weight), and
# the arm's eigenmodes (reduction: arm) carry the elbow's load.
# Run:  relocate describe examples/vertical_two_link.yaml
name: vertical_two_link
material: {E: 7.0e10, rho: 2700, damping: 1.0e-3}   # aluminium
modes: 3
reduction: arm
kinematics: quadratic
gravity: [0.0, -9.81]                               # m/s^2: the y axis points up
bodies:
  - name: upper_arm
    # hangs along -y at joint angle 0
    joint: {kind: revolute, parent: ground, at: [0.0, 0.0], angle: -1.5707963267948966}
    parts:
      - {kind: rigid, start: 0.0, end: 0.05, mass: 0.40, inertia: 2.0e-4}
      - {kind: elastic, start: 0.05, end: 0.30, thickness: 2.0e-3, height: 0.05, elements: 12}
      - {kind: rigid, start: 0.30, end: 0.34, mass: 0.60, inertia: 3.0e-4}
  - name: forearm
    joint: {kind: revolute, parent: upper_arm, at: 0.34}
    parts:
      - {kind: rigid, start: 0.0, end: 0.04, mass: 0.20, inertia: 8.0e-5}
      - {kind: elastic, start: 0.04, end: 0.24, thickness: 1.5e-3, height: 0.03, elements: 12}
      - {kind: rigid, start: 0.24, end: 0.26, mass: 0.08, inertia: 4.0e-6}
end_effector: {body: forearm}
trajectory: {start: [0.12, -0.40], end: [0.30, -0.40], t0: 0.2, tf: 1.2, horizon: 1.6}
