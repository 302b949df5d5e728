# The scene of the thesis (Table 3.1): two tables, six movable objects and an openable box
# modelled as base and lid. Keys under `objects` are the motion-capture rigid-body ids.
# Sizes are full extents in metres along the object's local x, y, z; colours are RGBA in 0..1.
name: thesis
objects:
  1: {name: table, type: table, shape: cube, size: [0.80, 0.80, 0.02], color: [0.55, 0.40, 0.25, 1.0], properties: [plane, scrubbable]}
  2: {name: bigtable, type: table, shape: cube, size: [1.60, 0.80, 0.02], color: [0.45, 0.32, 0.20, 1.0], properties: [plane, scrubbable]}
  3: {name: cup, type: cup, shape: cylinder, size: [0.08, 0.08, 0.10], color: [0.90, 0.90, 0.95, 1.0], properties: [movable, pourable, drinkable, scrubbable]}
  4: {name: bowl, type: bowl, shape: cube, size: [0.20, 0.205, 0.065], color: [0.85, 0.65, 0.30, 1.0], properties: [movable, pourto, scrubbable]}
  5: {name: scrubber, type: scrubber, shape: cylinder, size: [0.03, 0.03, 0.37], color: [0.20, 0.60, 0.85, 1.0], properties: [movable, scrubber]}
  6: {name: box, type: box, shape: cube, size: [0.20, 0.15, 0.13], color: [0.70, 0.55, 0.40, 1.0], properties: [movable, plane]}
  7: {name: bigbox, type: box, shape: cube, size: [0.31, 0.31, 0.165], color: [0.60, 0.48, 0.35, 1.0], properties: [movable, plane]}
  8: {name: openable_base, type: openable_box, shape: cube, size: [0.205, 0.20, 0.065], color: [0.30, 0.70, 0.40, 1.0], properties: [movable, pourto]}
  9: {name: openable_lid, type: lid, shape: cube, size: [0.205, 0.20, 0.001], color: [0.25, 0.55, 0.30, 1.0], properties: [openable],
      lid: {base: openable_base, hinge_axis: [1.0, 0.0, 0.0], hinge_point: [0.0, -0.10, 0.0]}}
skeleton:
  # OptiTrack Motive's upper-body template, in Motive's bone names.
  joints: [Hip, Ab, Chest, Neck, Head, LShoulder, LUArm, LFArm, LHand, RShoulder, RUArm, RFArm, RHand]
  head: Head
  left_hand: LHand
  right_hand: RHand
gaze:
  headset: 10
