# A harder lab: more tracking trouble, a poorer eye tracker and sloppy annotators.
name: noisy-lab
tracking:
  marker_jitter_m: 0.002
  dropouts_per_min: 4.0
  dropout_mean_s: 0.5
  head_glitches_per_min: 2.0
gaze:
  noise_deg: 3.0
  blinks_per_min: 25.0
  timestamp_jitter: 0.3
annotator_jitter_s: 0.15
