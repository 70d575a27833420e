"""The pure core: the paper's maths and the data it works on.

No I/O, no Zenoh, no clocks: the same functions drive the lockstep simulator and every robot
process. Nothing here imports from another layer of the project.
"""
