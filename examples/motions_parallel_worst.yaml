# The worst held-out motion of the parallel preset's comparison (docs/workspace.md):
# motion 6 of examples/motions_parallel_held_out.yaml alone, the longest of its lines.
# `relocate optimize parallel --parameters weights --motions` on it gives the best error
# any weights reach on that motion: a floor of every output's worst held-out error.
motions:
  - {kind: line, start: [0.5798171103940791, 0.9412662414698789],
     end: [0.7351723029741993, 0.7717048309017571], t0: 0.2, tf: 1.2, horizon: 1.6}
