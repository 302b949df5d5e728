"""Live capture: NatNet and Pupil protocols and clients, stand-in devices, recorder."""
