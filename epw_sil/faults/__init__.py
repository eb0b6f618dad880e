"""The fault drill's injections (``epw-fault-drill``, :mod:`epw_sil.cli.fault_drill`): each
fault in a fresh SIL, measured from outside.  The faults, their expectations and the verdicts
are :mod:`epw_sil.drill`'s.

- :mod:`.probe`: starting and ending a run, the bag's stamps and samples, the last words;
- :mod:`.outsider`: the outside rclpy node that injects and watches;
- :mod:`.drive_cases`, :mod:`.process_cases`, :mod:`.hostile`: the faults (``f_<name>``).
"""
