"""Everything on the bus: the protocol (keys, schemas, envelope), the Zenoh transport, and the
processes of a real swarm (robot, world, recorder, rogue, supervisor) with fault injection.

These modules add transport, timing and failure handling around the core and the world model;
they decide nothing the simulator would decide differently.
"""
