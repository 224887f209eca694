"""The launcher's structure: the stack description (one mass model), the FE-beam bending modes and
the trimmed loads with the Qalpha envelope. Above :mod:`vegasim.plant`: the envelope is derived
from the nominal ascent; the plant reads the tables this package writes, never its code.
"""
from ._bending import (BeamModel, beam_matrices, beam_model, FreeFreeModes, free_free_modes, BendingModes, bending_modes,
                       derive_bending_table, mac_matrix, track_modes, bending_inputs)
from ._loads import (derive_structural_tables, POISSON, knockdown, allowable_line_load, unit_bending_moment, axial_load,
                     QalphaEnvelope, qalpha_envelope, derive_qalpha_envelope_table, qalpha_inputs, KPA_DEG,
                     WallAllowable, wall_allowables, drag_share, KNOCKDOWNS, DRAG_SHARES, envelope_band, BAND_VARIANTS)
from ._stack import (Segment, Item, Grain, Stack, load_stack, derive_mass_properties_table, mass_inputs, STACK_COLUMNS,
                     ITEM_COLUMNS, WALL_TYPES)

__all__ = ["BeamModel", "beam_matrices", "beam_model", "FreeFreeModes", "free_free_modes", "BendingModes",
           "bending_modes", "derive_bending_table", "mac_matrix", "track_modes", "bending_inputs",
           "derive_structural_tables", "POISSON", "knockdown", "allowable_line_load", "unit_bending_moment",
           "axial_load", "QalphaEnvelope", "qalpha_envelope", "derive_qalpha_envelope_table", "qalpha_inputs",
           "KPA_DEG", "Segment", "Item", "Grain", "Stack", "load_stack", "derive_mass_properties_table",
           "mass_inputs", "STACK_COLUMNS", "ITEM_COLUMNS", "WALL_TYPES", "WallAllowable", "wall_allowables",
           "drag_share", "KNOCKDOWNS", "DRAG_SHARES", "envelope_band", "BAND_VARIANTS"]
