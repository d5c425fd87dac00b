# A planar five-bar: two motors at the base (revolute joints on the ground 0.25 m apart),
# flexible proximal links (aluminium strips between a motor hub and an elbow mass) and
# passive rigid distal links that meet at the end-effector, where the loop is cut
# (relocate.systems.schema: one loop, n_r = 4 joint coordinates = 2 task + 2 loop
# equations). Units SI, angles in rad.
#   relocate describe examples/five_bar.yaml --plot five_bar.png
#   relocate optimize examples/five_bar.yaml
name: five_bar
material: {E: 7.0e10, rho: 2700, damping: 1.0e-3}   # aluminium
modes: 2
reduction: bare
bodies:
  - name: proximal_1
    joint: {kind: revolute, parent: ground, at: [0.0, 0.0], angle: 1.9198621771937625}
    parts:
      - {kind: rigid, start: 0.0, end: 0.04, mass: 0.30, inertia: 1.5e-4}
      - {kind: elastic, start: 0.04, end: 0.32, thickness: 2.0e-3, height: 0.04, elements: 12}
      - {kind: rigid, start: 0.32, end: 0.35, mass: 0.25, inertia: 1.0e-4}
  - name: proximal_2
    joint: {kind: revolute, parent: ground, at: [0.25, 0.0], angle: 1.2217304763960306}
    parts:
      - {kind: rigid, start: 0.0, end: 0.04, mass: 0.30, inertia: 1.5e-4}
      - {kind: elastic, start: 0.04, end: 0.32, thickness: 2.0e-3, height: 0.04, elements: 12}
      - {kind: rigid, start: 0.32, end: 0.35, mass: 0.25, inertia: 1.0e-4}
  - name: distal_1
    joint: {kind: revolute, parent: proximal_1, at: 0.35, angle: -1.2, actuated: false}
    parts:
      - {kind: rigid, start: 0.0, end: 0.40, mass: 0.20, inertia: 2.7e-3}
  - name: distal_2
    joint: {kind: revolute, parent: proximal_2, at: 0.35, angle: 1.2, actuated: false}
    parts:
      - {kind: rigid, start: 0.0, end: 0.40, mass: 0.20, inertia: 2.7e-3}
end_effector: {body: distal_1, x: 0.40}
loops:
  - {name: distal_2-distal_1, body_a: distal_2, x_a: 0.40, body_b: distal_1, x_b: 0.40}
trajectory: {start: [0.125, 0.62], end: [0.225, 0.52], t0: 0.2, tf: 1.2, horizon: 1.6}
