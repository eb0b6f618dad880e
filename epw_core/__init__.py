"""The ground floor every package stands on (no rclpy, no messages).

- :mod:`.errors`: :class:`~.errors.EpwError`, the one error base;
- :mod:`.validate`: checks that name the field, the value and the allowed range;
- :mod:`.scenario_file`: the scenario file (``paper_scenario.yaml`` its defaults), its sections
  and keys;
- :mod:`.signals`: time signals of a scenario (piecewise-linear grade, steering schedules).
"""
