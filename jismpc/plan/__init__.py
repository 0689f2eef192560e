"""Footstep plans: footprints as data, their generators and checks, the plan's references in time."""
