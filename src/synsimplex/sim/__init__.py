"""Closed-loop simulation on highway-env (docs/design.md "Closed loop and experiments"; docs/simulator.md).

* :mod:`synsimplex.sim.world` — road, ego (bicycle model), parked boxes, LiDAR mount, collisions.
* :mod:`synsimplex.sim.scenarios` — ``ScenarioConfig`` / ``load_scenario`` (examples/scenarios/*.yaml).
* :mod:`synsimplex.sim.runner` — ``run_episode(scenario, architecture, seed)`` → ``EpisodeResult``.
* :mod:`synsimplex.sim.metrics` — CR, TC, RCR, interventions.

Submodules are imported on demand (highway-env and pygame load with :mod:`~synsimplex.sim.world`).
"""
