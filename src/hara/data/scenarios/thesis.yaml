# The thesis's lab (chapter 3): every key of a scenario file with its default value.
# `hara simulate --scenario FILE` uses a file like this; leave out any key to keep its default.
name: thesis
scene: ../thesis_scene.yaml        # a scene file, relative to this file, or an embedded scene mapping
layout:                            # where the static planes stand; the actor works at their local -y side
  bigtable: {position: [0.3, 0.9], top_z: 0.75, yaw_deg: 0.0}
  table: {position: [-1.0, -0.4], top_z: 0.75, yaw_deg: 90.0}
actors:                            # sessions alternate between the actors
  - {name: actor1, height_m: 1.80, speed: 1.0, right_hand: 0.8, both_hands_carry: 0.8, both_hands_scrub: 0.7}
  - {name: actor2, height_m: 1.65, speed: 0.85, right_hand: 0.75, both_hands_carry: 0.8, both_hands_scrub: 0.7}
activities:                        # shares of the instructions (a balanced random bag), and pauses between them
  placing: 0.40
  pouring: 0.12
  drinking: 0.09
  opening: 0.115
  closing: 0.115
  scrubbing: 0.16
  pause_probability: 0.83
timing:                            # seconds, metres, degrees; [min, max] ranges are drawn uniformly
  pause_mean_s: 3.0
  pause_shape: 2.0
  pause_min_s: 0.4
  edge_pause_s: [0.5, 1.5]
  fitts_intercept_s: 0.25
  fitts_slope_s: 0.15
  variability: 0.15
  reaction_s: [0.05, 0.15]
  release_s: [0.15, 0.4]
  walk_speed_m_s: 0.85
  turn_speed_deg_s: 150.0
  pour_tilt_deg: [135.0, 155.0]
  pour_hold_s: [0.2, 0.7]
  drink_tilt_deg: [80.0, 100.0]
  drink_hold_s: [0.2, 0.7]
  lid_open_deg: [100.0, 120.0]
  open_s: [0.7, 1.4]
  close_s: [0.6, 1.1]
  scrub_mean_s: 7.0
  scrub_shape: 6.0
  scrub_frequency_hz: [1.2, 2.0]
tracking:                          # motion-capture realism (thesis A.1)
  marker_jitter_m: 0.0005
  dropouts_per_min: 1.0            # per rigid body
  dropout_mean_s: 0.25
  head_glitches_per_min: 0.3
  head_glitch_mean_s: 0.4
gaze:
  lead_s: [0.5, 1.0]               # eye-hand span before a grasp; 0 for no lead
  noise_deg: 1.5
  blinks_per_min: 15.0
  blink_mean_s: 0.15
  rate_hz: 200.0
  timestamp_jitter: 0.15
  fixation_mean_s: 0.45
annotator_jitter_s: 0.0            # noise on every label boundary, seconds
frame_rate_hz: 120.0
