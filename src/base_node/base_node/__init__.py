"""base_node: the discrete actions executed closed-loop on a velocity-controlled robot base."""
