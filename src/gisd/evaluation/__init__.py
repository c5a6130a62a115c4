"""Measuring skills: coverage, skill plots, orbit consistency."""
