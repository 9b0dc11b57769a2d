"""Closed-loop simulation on highway-env (docs/design.md "Closed loop and experiments"; docs/simulator.md).

* :mod:`synsimplex.sim.world` — road, ego (bicycle model), parked boxes, LiDAR mount, collisions
  (its set-up in :mod:`~synsimplex.sim.world_config`, the vehicle and brake in
  :mod:`~synsimplex.sim.vehicle`, footprints in :mod:`~synsimplex.sim.geometry`).
* :mod:`synsimplex.sim.scenarios` — ``ScenarioConfig`` / ``load_scenario`` (examples/scenarios/*.yaml;
  the pieces in ``distributions``, ``scenario_sections``, ``scenario_placement``, ``scenario_config``,
  ``scenario_overrides``, ``strict_yaml``, ``scenario_files``).
* :mod:`synsimplex.sim.runner` — ``run_episode(scenario, architecture, seed)`` → ``EpisodeResult``
  (the stages in ``Episode``; the ML layer in ``mission_setup``, the result in ``episode_result``).
* :mod:`synsimplex.sim.metrics` — CR, TC, RCR, interventions.

Submodules are imported on demand (highway-env and pygame load with :mod:`~synsimplex.sim.world`).
"""
