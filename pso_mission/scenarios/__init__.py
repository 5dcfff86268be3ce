"""The built-in scenarios (package data): ``paper-1``, ``paper-2``, ``paper-3``, the paper's Table 4.

Found with :func:`importlib.resources.files`; :func:`pso_mission.planning.scenario.load_scenario`
reads them by name. ``tools/make_paper_scenarios.py`` writes them.
"""
