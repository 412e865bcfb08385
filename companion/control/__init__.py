"""Position/attitude control: the SE(3) tracking controller."""
