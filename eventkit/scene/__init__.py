"""Scenes: the model and its JSON, the paper's and random scenes, clutter, scene files, and
the pole's ground truth. No MuJoCo: the simulator turns a scene into MJCF."""
