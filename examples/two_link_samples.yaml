# The two-link example arm (examples/two_link.yaml) along a motion from the user's own
# planner: the samples of two_link_samples.csv (t, x, y every 20 ms, at rest at both
# ends), which the spec's loader reads into the trajectory (the API takes the same
# samples inline: trajectory {kind: samples, t: [...], points: [[x, y], ...]}).
# Run:  relocate describe examples/two_link_samples.yaml --plot path.png
name: two_link_samples
material: {E: 7.0e10, rho: 2700, damping: 1.0e-3}   # aluminium
modes: 2
reduction: bare
bodies:
  - name: upper_arm
    # hangs along -y at joint angle 0: the frame of Eq. (10)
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
trajectory: {kind: samples, csv: two_link_samples.csv, horizon: 1.6}
