"""Written studies and files for people: chapter reports, planner comparisons, plan outputs."""
