"""Role allocation by auction, pure: who is the watcher, pusher i of k, or a spare.

MURDOCH-style (Gerkey & Matarić, ICRA 2002), without a central auctioneer: every robot runs the
same core on the messages it hears. A robot that finds a role vacant announces it; free robots
bid a cost from their own pose (distance and turning to the role's station); the announcer
awards; the holder renews every tick; a holder silent for the grace period loses the role to a
new auction, and of two claims to one role the earlier award (then the lower id) stands.
No await, clock, randomness or bus: inputs in, messages and decisions out, like
agents/strategy. Modules:

* ``drafts``   — what the core hears and says (the role messages without their headers);
* ``fitness``  — a robot's cost for a role's station;
* ``stations`` — where each role is done from at the start (the formation, from the scenario);
* ``claims``   — the views of who holds what, and which of two claims stands;
* ``auction``  — one robot's whole tick (``role_tick``) and its configuration;
* ``wire``     — drafts to and from the contract's messages (bus_schemas.messages);
* ``network``  — a pure lockstep bus for several cores, with loss, delay, partitions and
  crashes: the test double the property tests drive, shipped as code of its own.
"""
