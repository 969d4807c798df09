"""Simulator core: pymunk world, synchro-drive robots, omnidirectional camera, behaviours."""
