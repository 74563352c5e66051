# gazebench eval: uniform random actions, seeded by `seed` (the floor). Needs no checkpoint.
name: random
