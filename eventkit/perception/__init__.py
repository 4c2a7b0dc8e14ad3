"""The perception stages of the paper: the spiking Hough network, lines, the pole, depth,
head motion, control, the frame-based baseline, and the chain that runs them slot by slot."""
