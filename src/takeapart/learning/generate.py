"""Moved: the demonstration generator is `takeapart.demos`.

It drives a simulated cell and the planner's scenes, so it sits above planning and world;
learning only reads what it records. This re-export keeps `takeapart.commands.demos` working
until that module imports `takeapart.demos` itself; it is the last import of learning on
planning (listed as a known exception in tests/test_structure.py) and goes away with it.
"""

from __future__ import annotations

from takeapart.demos import (
    DemoGenerator,
    GeneratedDemo,
    GenerationError,
    GenerationResult,
    GeneratorConfig,
    PartClass,
    generate_demonstrations,
    min_jerk,
    min_jerk_via,
    motion_needs,
    part_classes,
    reach_bounds,
)

__all__ = [
    "DemoGenerator",
    "GeneratedDemo",
    "GenerationError",
    "GenerationResult",
    "GeneratorConfig",
    "PartClass",
    "generate_demonstrations",
    "min_jerk",
    "min_jerk_via",
    "motion_needs",
    "part_classes",
    "reach_bounds",
]
