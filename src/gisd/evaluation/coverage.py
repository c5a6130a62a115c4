"""State coverage as METRA counts it and as GISD reports it (`gisd.training.coverage`, where the trainer's
periodic evaluation reads it)."""

from gisd.training.coverage import coverage, dead_ends_reached, region_coverage, visited_cells

__all__ = ["coverage", "dead_ends_reached", "region_coverage", "visited_cells"]
