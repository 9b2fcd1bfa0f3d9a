"""The `planning` family (paper Sec. 4.4, App. B.9), registered here like every family; the protocol lives in
zoo/planning, which this module imports by name, so the static import graph sees it."""
from registry import METRICS
from zoo.planning.run import RANDOM, PlanConfig, planning_chance, planning_family, planning_references

METRICS.register("planning", config=PlanConfig, keys=("planning/*",), chance=planning_chance,
                 higher=("planning/success*", "planning/coverage*", "planning/aggregate*"),
                 references=planning_references,
                 reference_keys=(f"planning/*{RANDOM}", "planning/sim_*"))(planning_family)
