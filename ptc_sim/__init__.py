"""ptc_sim: the PyBullet youBot world, its holding brake and the simulator node."""
