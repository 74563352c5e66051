# gazebench eval: gazebench.envs.kitchen.oracle.GreedyOracle (the ceiling). It reads the
# layout's nav grid and target position, walks the geodesic shortest path to the nearest
# success cell and turns to face the target. Needs no checkpoint.
name: greedy_oracle
