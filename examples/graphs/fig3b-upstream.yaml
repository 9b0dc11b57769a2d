# Paper Fig. 3b — upstream M2S use (Theorem 4: inadmissible).
# E (e.g. a preprocessing stage) feeds D_M; the proposed M2S edge E -> D_S opens the fault path
# E -> D_S -> A that Perception Simplex structurally excludes.
#   synsimplex graph check examples/graphs/fig3b-upstream.yaml --evidence D_M=1,E=1
#   -> ML = f1 = 0.6, PS = 0, SS = f1 f3 = 0.3 > 0; exit status 1.
name: fig3b-upstream
nodes: [E, D_M, D_S, A]
edges:
  - {from: E, to: D_M, f: 0.7}    # f2
  - {from: D_M, to: A, f: 0.6}    # f1
simplex: {covered: D_M, monitor: D_S}
m2s: [E]
m2s_f: {E: 0.5}                   # f3
