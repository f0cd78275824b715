"""The fault matrix (issue 10, ``make faults``): the vehicle in the water, processes killed and
hardware broken at every phase of the default dive, judged by the plant's true depth.

- ``cases``: what is run (kills, plant faults, the split-launcher experiment, HIL);
- ``judge``: max true depth, time until surfaced or back under control, the verdict;
- ``runner``: one case: the plant alone in one launcher (free-running sim time at a real-time
  factor: the water), the vehicle computer in a second one, a monitor node in this process;
- ``report``: the Markdown table; ``python -m vbs_bringup.fault_matrix`` runs them.
"""
