# Paper Fig. 3a — independent M2S use (Theorem 2; the risk ordering PS <= SS <= ML is Theorem 3).
# B (e.g. lane detection) and D_M (obstacle detection) feed the downstream node A on disjoint
# branches; the safety layer D_S covers D_M and uses B through the proposed M2S edge B -> D_S.
#   synsimplex graph check examples/graphs/fig3a-independent.yaml --evidence B=1,D_M=1
#   -> ML = f1 + f2 - f1 f2 = 0.72, PS = f1 = 0.3, SS = f1 + f2 f3 - f1 f2 f3 = 0.51 (PS <= SS <= ML)
#   synsimplex graph check examples/graphs/fig3a-independent.yaml --evidence B=0,D_M=1
#   -> PS = SS = 0 (the Perception Simplex guarantee is kept); exit status 0.
name: fig3a-independent
nodes: [B, D_M, D_S, A]
edges:
  - {from: B, to: A, f: 0.3}      # f1
  - {from: D_M, to: A, f: 0.6}    # f2
simplex: {covered: D_M, monitor: D_S}
m2s: [B]
m2s_f: {B: 0.5}                   # f3
