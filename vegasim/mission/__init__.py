"""Mission data: loading and validation (``mission.toml`` and its tables), derived tables that
know their inputs (``derived.json``), the thrust table and the aerodynamic deck from the outline. The bottom layer: imports no other
vegasim package.
"""
from ._derived import (RECORD, StaleError, fingerprint, record, check_derived, derived_tables, write_derived_csv,
                       read_derived_csv, data_digest, columns_digest)
from ._load import (MissionError, Mission, Table, load_mission, read_mission_toml, mission_folder, read_table, MISSIONS_DIR,
                    FLAGS, UNUSED_FIELDS)
from ._thrust import ThrustCurve, thrust_curve, derive_thrust_table, P0
from ._aero import (Outline, NormalForceDistribution, read_outline, slender_body_distribution,
                    read_normal_force_distribution, derive_aero_tables, OUTLINE_FILE, DISTRIBUTION_FILE)

__all__ = ["RECORD", "StaleError", "fingerprint", "record", "check_derived", "derived_tables",
           "write_derived_csv", "read_derived_csv", "data_digest", "columns_digest", "MissionError",
           "Mission", "Table", "load_mission", "read_mission_toml", "mission_folder", "read_table",
           "MISSIONS_DIR", "FLAGS", "UNUSED_FIELDS", "ThrustCurve", "thrust_curve", "derive_thrust_table",
           "P0", "Outline", "NormalForceDistribution", "read_outline", "slender_body_distribution",
           "read_normal_force_distribution", "derive_aero_tables", "OUTLINE_FILE", "DISTRIBUTION_FILE"]
