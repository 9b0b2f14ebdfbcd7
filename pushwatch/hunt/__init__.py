"""`pushwatch hunt`: fault plans (and worlds) drawn from a space, invariants, shrinking."""
