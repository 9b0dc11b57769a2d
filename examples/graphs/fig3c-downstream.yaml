# Paper Fig. 3c — downstream M2S use (rejected: the edge C -> D_S would close the cycle
# C -> D_S -> (pair output) -> C; outside the acyclic single-cycle model, §Downstream Functions).
# C (e.g. obstacle refinement) consumes D_M's output; B is an independent branch.
#   synsimplex graph check examples/graphs/fig3c-downstream.yaml --evidence D_M=1
#   -> C rejected (reported as inadmissible), exit status 1; the SS risk leaves the rejected edge out.
name: fig3c-downstream
nodes: [B, D_M, C, D_S, A]
edges:
  - {from: B, to: A, f: 0.3}
  - {from: D_M, to: C, f: 0.8}
  - {from: C, to: A, f: 0.6}
simplex: {covered: D_M, monitor: D_S}
m2s: [C]
m2s_f: {C: 0.5}
