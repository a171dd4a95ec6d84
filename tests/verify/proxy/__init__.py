"""Tests of the 2D pymunk proxy, the closed-loop replay and its pictures (issue 7)."""
