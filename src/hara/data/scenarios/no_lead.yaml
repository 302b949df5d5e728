# Ablation: the gaze reaches an object only when the hand does (no eye-hand lead).
# Everything else is the thesis's lab.
name: no-lead
gaze:
  lead_s: 0
