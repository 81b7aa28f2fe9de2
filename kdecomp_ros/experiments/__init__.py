"""The experiment harness: how the robot moves and is observed in `kdecomp fit` / `adapt`."""
