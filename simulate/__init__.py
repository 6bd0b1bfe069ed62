"""Simulation of rollers among posts (paper eqs. 1-2) and synthetic movies."""
