"""Run-time services shared by every command: errors, run dirs, logging, checkpoints, seeding."""
