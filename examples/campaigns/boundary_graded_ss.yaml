# Issue 10.6 / 18 boundary falsification: every draw in the guarantee envelope, at its edge.
#   ego speed 0.97-1.0 x the draw's own computed v_max_safe; h_min at its cell edge (the smallest
#   height with the same d_det, so the same v_max_safe); two obstacle classes: a car-sized face
#   exactly as narrow as the guarantee assumes (1.8 m) and 0-2 cm above h_min, and a pedestrian-sized
#   target (0.5 m wide, 1.5 m high, 0.5 m deep; in the envelope only where the layer's obstacle model
#   covers it); worst-case first detection: the obstacle hidden from the LiDAR until the sensor is
#   within d_det of its own height and width, the first frame after that 0-99.9 % of a frame
#   interval later, delivered one tick after capture (deadline + control period of tau); bounded
#   worst-case LiDAR noise (range +-sigma, inclination +-0.02 deg: one of 24 sign patterns per draw,
#   lidar/noise_patterns.py) with the distance error it causes taken off in adjust; the footprint
#   overlapping the ego's path by only 5-50 cm, left or right; the ML fault active from t = 0 and a
#   decoy ML detection 0-3 m (or 15 m) behind the missed obstacle on its bearing; the brake
#   actuator on (0.1 s dead time, 0.2 s ramp).
# GRADED: boundary_ss.yaml on a graded road. The layer states its default road model (grade 6 %,
#   relative grade 2 %, pitch tolerance 0.5 deg) WITHOUT grade changes ahead
#   (safety.road_grade_change_max 0): the simulated road has one constant grade per draw, so the
#   constant-slope envelope is the true edge of this world (with crests and sags stated, the default,
#   v_max_safe would be lower and every draw further inside its world's edge). Every draw takes a road
#   grade over the whole +-6 % (gravity on the ego, sim/vehicle.py) and a LiDAR pitch relative to the
#   road ahead over the whole +-(atan 2 % + 0.5 deg) = +-1.6458 deg (sim/lidar_pitch.py), both
#   rounded towards 0 so that every draw stays inside the road model (docs/experiments.md).
#   The pedestrian class is STATED as the layer's obstacle model for its draws (layer_model: true:
#   safety.obstacle_width_m 0.5, h_min 1.5 m at its cell edge), so they are in the envelope too.
#   synsimplex campaign examples/campaigns/boundary_graded_ss.yaml --out campaigns/boundary-graded --jobs 1
name: boundary-graded-ss
scenario: exp1_in_lane          # parked vehicle in the ego lane, missed by the ML layer
episodes: 300
seed: 0
architectures: [ss]
set:
  preset: default               # no "cruise above v_max_safe" requirement of the paper preset
  sim.end_when_passed: true     # stop once the obstacle is behind the ego: the outcome is settled
  sim.frame_delivery_delay_s: 0.05  # a frame reaches the layer one tick after capture: uses the deadline + control period of τ (0.07 s)
  safety.adjust_scale: 1.0          # no range-error margin: the simulated LiDAR and localisation are exact
  safety.adjust_offset_m: 0.0       #   (the default 0.95 d - 0.1 m would leave 2.0-3.2 m of slack at d_det);
                                    #   boundary.noise_patterns raises it by the noise's distance error
  safety.road_grade_change_max: 0.0  # constant grades only in this world (see GRADED above)
ranges:
  obstacle_distance_m: [80.0, 125.0]  # beyond every draw's braking distance at t = 0 (shifted < 3 m to place the reveal)
choices:
  sensor: [carla-64, hdl64]
  fault: [replay, drop]
  lidar_rate_hz: [10.0, 20.0]
boundary:
  ego_speed_ratio: [0.97, 1.0]
  obstacle_height_margin_m: [0.0, 0.02]
  obstacle_min_width: true
  lateral_overlap_m: [0.05, 0.5]
  h_min_at_cell_edge: true            # h_min = the smallest height with the same d_det (same v_max_safe)
  reveal_at_detection_distance: true  # hidden from the LiDAR until within d_det of its height
  reveal_frame_lag_ratio: [0.0, 0.999]  # the first frame after the reveal comes 0-99.9 % of a period later
  obstacle_classes:                   # drawn uniformly; each revealed at d_det of its own height and width
    - {name: car}                     #   the guarantee's width, h_min (cell edge) + 0-2 cm
    - {name: pedestrian, width_m: 0.5, height_m: 1.5, length_m: 0.5, layer_model: true}  # stated as the layer's model for the draw
  noise_patterns: [all]               # one bounded worst-case sign pattern per draw (24)
  decoy_gap_m: [[0.0, 3.0], [15.0, 15.0]]  # the decoy 0-3 m behind the missed obstacle, or 15 m
  road_grade: [-0.06, 0.06]           # the layer's road_grade_max (6 %), downhill and uphill
  lidar_pitch_deg: [-1.6458, 1.6458]  # atan(0.02) + 0.5 deg = 1.64576 deg, rounded towards 0 (decimals 3)
executor: process
