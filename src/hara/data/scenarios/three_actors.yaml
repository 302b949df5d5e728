# Three actors of different size, speed and handedness; a left-hander among them.
name: three-actors
actors:
  - {name: tall, height_m: 1.92, speed: 1.1, right_hand: 0.85}
  - {name: small, height_m: 1.58, speed: 0.8, right_hand: 0.8}
  - {name: lefty, height_m: 1.72, speed: 1.0, right_hand: 0.15}
