"""Scenario and example mission files; installed as package data ``pso_mission.missions``."""
