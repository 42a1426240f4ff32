"""Equipment units as suppliers and tests deliver them (issue 11).

* :mod:`.rigid`: rigid-body transformation of interface points about a reference point, the
  6 x 6 rigid mass matrix from mass, CG and inertia;
* :mod:`.effective_mass`: a unit from a 6-DOF modal effective-mass table (on one point or on
  several feet);
* :mod:`.measured`, :mod:`.modal_fit`, :mod:`.craig_bampton`: measured apparent mass, its modal
  fit, Craig-Bampton models.

Every unit implements the unit protocol of :class:`impmob_uq.model.EquipmentUnit`
(:data:`impmob_uq.model.UNIT_PROTOCOL`), so the solver couples them all alike.
"""
