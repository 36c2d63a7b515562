"""takeapart: a team of robot arms takes a product apart.

Perception, task decomposition and allocation, GMM-informed motion planning and reactive
collision handling for multi-robot disassembly, on a simulated dual-UR10e cell. The system
follows Shaarawy et al., "Hybrid Task and Motion Planning with Reactive Collision Handling for
Multi-Robot Disassembly of Complex Products" (shared/paper); see shared/DESIGN.md for the map.
"""

__version__ = "0.1.0"
